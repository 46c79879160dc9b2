"""The service's particle snapshots: a study asks with ``snapshots: N``; each case keeps a zip.

The engine writes a batch's VTK files (gelsweep.engine.snapshots: a .pvd series of .vtu files per
case) into a folder of its own under ``<root>/.incoming/<lease token>``; when the batch ends
the worker packs each case's files into ``<root>/<study id>/<case id>.zip``, or, for a case
over ``max_snapshot_bytes``, writes ``<case id>.not-kept.txt`` with the reason instead, and
removes the batch folder. The zip holds the files at its top level, so a cached copy (an
identical case served from the store) is the donor's zip copied as it is.

The request is part of what a case's result is: the snapshot interval is appended to the
batch key (a batch takes one interval) and to the parameter hash (a result kept without
snapshots, or with another interval, is not served to a case that asks for them), so cases
without snapshots keep the keys and hashes they had before studies could ask for them.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import zipfile
from dataclasses import dataclass
from pathlib import Path

from sqlalchemy.engine import make_url

__all__ = ["SnapshotStore", "every_of", "batch_key", "case_hash", "default_root"]


def every_of(spec: dict | None) -> int:
    """The snapshot interval [curve samples] a stored study spec asks for; 0: none (a spec from before the field)."""
    v = (spec or {}).get("snapshots") or 0
    return int(v) if isinstance(v, int) and not isinstance(v, bool) and v > 0 else 0


def batch_key(key: str, every: int) -> str:
    """The scenario's batch key, with the interval when snapshots are asked for (one interval per engine batch)."""
    return f"{key}|snapshots={every}" if every else key


def case_hash(params_hash: str, every: int) -> str:
    """The result cache's key: the parameter hash, bound to the interval when snapshots are asked for."""
    return hashlib.sha256(f"{params_hash}|snapshots={every}".encode()).hexdigest() if every else params_hash


def default_root(database_url: str) -> Path:
    """``<stem>-snapshots`` beside a SQLite file; ``gelsweep-snapshots`` in the working folder otherwise."""
    try:
        url = make_url(database_url)
    except Exception:
        url = None
    if (
        url is not None
        and url.get_backend_name() == "sqlite"
        and url.database
        and url.database != ":memory:"
        and not url.database.startswith("file:")
    ):
        db = Path(url.database)
        return db.parent / f"{db.stem}-snapshots"
    return Path("gelsweep-snapshots")


@dataclass(frozen=True)
class SnapshotStore:
    root: Path
    max_bytes: int

    @classmethod
    def from_settings(cls, settings) -> SnapshotStore:
        root = Path(settings.snapshot_dir) if settings.snapshot_dir else default_root(settings.database_url)
        return cls(root=root, max_bytes=int(settings.max_snapshot_bytes))

    # ids come from the store (``s<hex>`` and ``s<hex>-NNNN``), never from a request's text
    def zip_path(self, study_id: str, case_id: str) -> Path:
        return self.root / study_id / f"{case_id}.zip"

    def note_path(self, study_id: str, case_id: str) -> Path:
        return self.root / study_id / f"{case_id}.not-kept.txt"

    def incoming(self, token: str) -> Path:
        """The folder one batch's engine writes into (removed by :meth:`discard_incoming`)."""
        return self.root / ".incoming" / token

    def discard_incoming(self, token: str) -> None:
        shutil.rmtree(self.incoming(token), ignore_errors=True)

    def not_kept(self, study_id: str, case_id: str) -> str | None:
        """Why a finished case that asked for snapshots kept none, or None."""
        try:
            return self.note_path(study_id, case_id).read_text(encoding="utf-8").strip()
        except OSError:
            return None

    def keep(self, study_id: str, case_id: str, folder: Path) -> Path | None:
        """Pack the case's files from ``folder`` into its zip (replacing an earlier one); None if not kept."""
        self.remove(study_id, case_id)
        files = sorted(p for p in Path(folder).iterdir() if p.is_file()) if Path(folder).is_dir() else []
        (self.root / study_id).mkdir(parents=True, exist_ok=True)
        total = sum(p.stat().st_size for p in files)
        why = None
        if not files:
            why = "the engine wrote no snapshot for this case"
        elif total > self.max_bytes:
            why = (
                f"its {len(files)} snapshot files take {total} bytes, over the limit of {self.max_bytes} bytes "
                "per case (GELSWEEP_MAX_SNAPSHOT_BYTES); ask for fewer (a larger `snapshots` interval)"
            )
        if why is not None:
            self.note_path(study_id, case_id).write_text(why + "\n", encoding="utf-8")
            return None
        out = self.zip_path(study_id, case_id)
        part = out.with_name(out.name + ".part")  # a reader never sees a half-written zip
        with zipfile.ZipFile(part, "w", compression=zipfile.ZIP_DEFLATED) as z:
            for p in files:
                z.write(p, arcname=p.name)
        os.replace(part, out)
        return out

    def copy(self, donor_study: str, donor_case: str, study_id: str, case_id: str) -> bool:
        """Give a case served from the store its donor's snapshots; False if the donor has none."""
        src = self.zip_path(donor_study, donor_case)
        if not src.is_file():
            return False
        self.remove(study_id, case_id)
        out = self.zip_path(study_id, case_id)
        out.parent.mkdir(parents=True, exist_ok=True)
        part = out.with_name(out.name + ".part")
        try:
            shutil.copyfile(src, part)
        except OSError:  # the donor's study deleted meanwhile, or a full disk: run the case instead
            part.unlink(missing_ok=True)
            return False
        os.replace(part, out)
        return True

    def remove(self, study_id: str, case_id: str) -> None:
        self.zip_path(study_id, case_id).unlink(missing_ok=True)
        self.note_path(study_id, case_id).unlink(missing_ok=True)
        try:
            (self.root / study_id).rmdir()  # only when empty: a case dropped after its study was deleted
        except OSError:
            pass

    def remove_study(self, study_id: str) -> None:
        shutil.rmtree(self.root / study_id, ignore_errors=True)
