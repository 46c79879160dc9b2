"""One Settings object, read from the environment (``GELSWEEP_*``, and ``DATABASE_URL``)."""

from __future__ import annotations

import os
import socket
from pathlib import Path

from pydantic import AliasChoices, Field, SecretStr, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict


def _default_worker_id() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="GELSWEEP_", extra="ignore", populate_by_name=True)

    database_url: str = Field(
        "sqlite:///gelsweep.db",
        validation_alias=AliasChoices("DATABASE_URL", "GELSWEEP_DATABASE_URL"),
        description="SQLAlchemy URL of the store",
    )
    max_cases: int = Field(2000, ge=1, description="largest study accepted (cases, seeds included)")
    batch_size: int = Field(64, ge=1, description="most cases one worker runs as one engine batch")
    device: str = Field("cpu", pattern="^(cpu|cuda(:[0-9]+)?)$", description="Warp device of the worker")
    lease_s: float = Field(60.0, gt=0, description="a running case whose heartbeat is older than this [s] is re-queued")
    heartbeat_s: float = Field(2.0, gt=0, description="heartbeat period of a running batch [s]")
    poll_s: float = Field(0.5, gt=0, description="idle worker's polling period [s]")
    max_attempts: int = Field(3, ge=1, description="a case whose lease expired this many times fails")
    engine_process: bool = Field(True, description="run engine batches in a child process (off: in the worker thread)")
    engine_jobs: int = Field(
        1,
        ge=1,
        le=256,
        description="CPU: engine child processes a batch is split over (cases dealt "
        "round-robin, results as in one batch); needs engine_process",
    )
    worker: bool = Field(True, description="whether `serve` starts an in-process worker")
    worker_diagnoses: bool = Field(True, description="an idle worker (no case to claim) runs a queued diagnosis")
    worker_id: str = Field(default_factory=_default_worker_id)
    page_size: int = Field(50, ge=1, le=1000, description="default page size of list routes")
    api_token: SecretStr | None = Field(
        None, description="when set, writes (every POST) need `Authorization: Bearer <token>`"
    )
    read_requires_token: bool = Field(False, description="reads need the token too (GET /health stays open)")
    max_body_bytes: int = Field(1_000_000, ge=1, description="largest request body accepted [bytes]; larger: 413")
    header_timeout_s: float = Field(
        10.0,
        gt=0,
        description="a connection whose request headers are not all in "
        "this long after it opened (or after the next request's first byte) is closed [s]",
    )
    keep_alive_s: int = Field(
        5,
        ge=1,
        description="an idle keep-alive connection is closed after this long [s]; "
        "behind a proxy, make it longer than the proxy's idle timeout to its upstream",
    )
    # memory: a particle of a batch takes about gelsweep.engine.genesis.BYTES_PER_PARTICLE (2 KiB); the
    # defaults fit a 24 GiB machine that also runs the API and the store
    max_case_particles: int = Field(
        2_000_000,
        ge=1,
        description="most particles one case may imply (its "
        "`particles`, or the count from porosity, radius and box) [-]; more: 422",
    )
    max_study_particles: int = Field(
        20_000_000,
        ge=1,
        description="most particles all cases of a study may imply together, seeds included [-]; more: 422",
    )
    worker_memory_bytes: int = Field(
        12 * 2**30,
        ge=1,
        description="memory budget of one engine batch [bytes]: a "
        "worker runs fewer cases together to stay under it, and fails a case alone over it",
    )
    packing_dir: Path | None = Field(
        None,
        description="server folder of packing CSV files that a study may name "
        "(`packing: NAME`); unset: a study gives its packings' content, no server file is read",
    )
    max_packing_bytes: int = Field(
        500_000,
        ge=1,
        description="largest packing content a study may carry, all its "
        "packings together, and largest file read from packing_dir [bytes]",
    )
    snapshot_dir: Path | None = Field(
        None,
        description="folder of the cases' VTK snapshots (a zip per case, under "
        "its study's id); unset: `gelsweep-snapshots` beside the SQLite file, or in the "
        "working folder for another store",
    )
    max_snapshot_bytes: int = Field(
        200 * 2**20,
        ge=1,
        description="most snapshot bytes one case may keep (its .vtu "
        "and .pvd files together) [bytes]; a case over it keeps none, and its download says why",
    )

    events_poll_s: float = Field(
        1.0,
        gt=0,
        le=60,
        description="how often a study page's live-progress stream (server-sent events) reads the study [s]",
    )
    events_max_s: float = Field(
        600.0,
        gt=0,
        description="longest one live-progress stream stays open [s]; the "
        "browser then reconnects, so an open tab holds no connection for good",
    )

    @model_validator(mode="after")
    def _jobs_on_cpu(self):
        if self.engine_jobs > 1 and self.device != "cpu":
            raise ValueError(
                f"engine_jobs: {self.engine_jobs} engine processes split a batch on the cpu device only, not {self.device}"
            )
        if self.engine_jobs > 1 and not self.engine_process:
            raise ValueError("engine_jobs: more than 1 needs engine_process (the split runs in engine child processes)")
        return self
