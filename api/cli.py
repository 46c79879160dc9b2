"""The service's commands, which api/console.py adds to the engine's in ``gelsweep``: serve, worker,
wait-for-db, submit, status, results, cancel, rerun, delete, submit-diagnosis, diagnosis-status, backup."""

from __future__ import annotations

import json
import logging
import os
import signal
import sys

import click

from .client import DEFAULT_URL, Client, ServiceError, dump_json

url_option = click.option(
    "--url", envvar="GELSWEEP_URL", default=DEFAULT_URL, show_default=True, help="service URL (env GELSWEEP_URL)"
)
token_option = click.option(
    "--token",
    envvar="GELSWEEP_API_TOKEN",
    default=None,
    help="API token, sent as 'Authorization: Bearer' (env GELSWEEP_API_TOKEN)",
)
device_option = click.option(
    "--device", default=None, help="Warp device of the worker: cpu or cuda[:N] (env GELSWEEP_DEVICE)"
)
db_option = click.option(
    "--database-url", default=None, help="SQLAlchemy URL (env DATABASE_URL; default sqlite:///gelsweep.db)"
)
jobs_option = click.option(
    "--jobs",
    type=int,
    default=None,
    help="CPU: split each batch over N engine processes, one core each (env GELSWEEP_ENGINE_JOBS; default 1)",
)


def _client_errors(c: Client):
    """One line, exit 1, for what a client command meets: the service's refusal, no service at
    the URL, a spec file that is not a YAML/JSON mapping."""
    from contextlib import contextmanager

    import httpx
    import yaml

    @contextmanager
    def guard():
        try:
            yield
        except ServiceError as e:
            raise click.ClickException(str(e)) from None
        except httpx.TransportError as e:
            raise click.ClickException(
                f"no gelsweep service at {c.url} ({type(e).__name__}: {e}); start one with `gelsweep serve` or give --url"
            ) from None
        except yaml.YAMLError as e:
            where = getattr(e, "problem_mark", None)
            at = f" at line {where.line + 1}, column {where.column + 1}" if where is not None else ""
            raise click.ClickException(f"spec is not valid YAML{at}: {getattr(e, 'problem', None) or e}") from None
        except ValueError as e:  # a spec that parses but is not a mapping
            raise click.ClickException(f"spec: {e}") from None

    return guard()


def _settings(device, database_url, **more):
    from pydantic import ValidationError

    from .settings import Settings

    over = {k: v for k, v in dict(device=device, database_url=database_url, **more).items() if v is not None}
    try:
        return Settings(**over)
    except ValidationError as e:
        bad = "; ".join(
            ": ".join(filter(None, (".".join(map(str, x["loc"])), x["msg"].removeprefix("Value error, "))))
            for x in e.errors()
        )
        hint = "; --device takes cpu or cuda[:N]" if any(x["loc"][:1] == ("device",) for x in e.errors()) else ""
        raise click.UsageError(f"bad setting ({bad}){hint}") from None


def _engine_desc(settings) -> str:
    return settings.device + (f", {settings.engine_jobs} engine processes" if settings.engine_jobs > 1 else "")


@click.command()
@click.option("--host", default="127.0.0.1", show_default=True)
@click.option("--port", default=8000, show_default=True, type=int)
@device_option
@db_option
@click.option("--worker/--no-worker", default=None, help="run the in-process worker (default on; env GELSWEEP_WORKER)")
@jobs_option
def serve(host, port, device, database_url, worker, jobs):
    """Run the API, the pages and an in-process worker (SQLite file by default)."""
    import uvicorn

    from .main import create_app

    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    settings = _settings(device, database_url, worker=worker, engine_jobs=jobs)
    click.echo(
        f"gelsweep: http://{host}:{port}/  store {settings.database_url}  worker {'on' if settings.worker else 'off'} ({_engine_desc(settings)})",
        err=True,
    )
    from .server import config

    uvicorn.Server(config(create_app(settings), settings, host, port, log_level="warning")).run()


@click.command()
@device_option
@db_option
@jobs_option
def worker(device, database_url, jobs):
    """Run a worker alone against the store (scale-out: one per GPU machine)."""
    from gelsweep.db import Database

    from .worker import Worker

    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    settings = _settings(device, database_url, engine_jobs=jobs)
    w = Worker(Database(settings.database_url), settings)
    click.echo(
        f"gelsweep worker {settings.worker_id} on {_engine_desc(settings)}, store {settings.database_url}", err=True
    )
    signal.signal(signal.SIGTERM, lambda *_: w.stop(timeout=0))  # a batch in flight goes back to the queue
    try:
        w.loop()
    except KeyboardInterrupt:
        w.stop(timeout=0)


@click.command("wait-for-db")
@db_option
@click.option("--timeout", default=60.0, show_default=True, type=float, help="give up after this many seconds")
def wait_for_db(database_url, timeout):
    """Wait until the store accepts connections (a container's pre-start step); exit 1 on timeout."""
    import time

    from sqlalchemy import create_engine, text

    url = _settings(None, database_url).database_url
    engine = create_engine(url, pool_pre_ping=True)
    t0, last = time.monotonic(), None
    try:
        while True:
            try:
                with engine.connect() as conn:
                    conn.execute(text("select 1"))
                click.echo(f"store {engine.url.render_as_string(hide_password=True)} is up", err=True)
                return
            except Exception as exc:  # not up yet: refused, DNS not ready, starting up
                last = exc
            if time.monotonic() - t0 > timeout:
                raise click.ClickException(f"store not reachable after {timeout:g} s: {type(last).__name__}: {last}")
            time.sleep(0.5)
    finally:
        engine.dispose()


@click.command()
@click.argument("spec", type=click.Path(exists=True, dir_okay=False))
@click.option("--wait", is_flag=True, help="wait for the study to finish, with a progress bar")
@url_option
@token_option
def submit(spec, wait, url, token):
    """Submit SPEC.yaml or SPEC.json; prints the study id."""
    with Client(url, token=token) as c:
        with _client_errors(c):
            sid = c.submit(spec)
        click.echo(sid)
        if wait:
            with _client_errors(c):
                s = c.wait(sid, progress=sys.stderr.isatty() or bool(os.environ.get("GELSWEEP_PROGRESS")))
            click.echo(f"{sid}: {s['status']} ({', '.join(f'{n} {k}' for k, n in s['counts'].items() if n)})", err=True)
            if s["status"] != "done":
                sys.exit(1)


@click.command()
@click.argument("study_id")
@url_option
@token_option
def status(study_id, url, token):
    """Print a study's status, case counts, progress and ETA as JSON."""
    with Client(url, token=token) as c:
        with _client_errors(c):
            s = c.study(study_id)
    keep = (
        "id",
        "name",
        "scenario",
        "status",
        "case_count",
        "counts",
        "progress",
        "eta_s",
        "created_at",
        "finished_at",
    )
    click.echo(json.dumps({k: s[k] for k in keep}, indent=1))


@click.command()
@click.argument("study_id")
@click.option(
    "--csv", "csv_path", type=click.Path(dir_okay=False, writable=True), help="write the per-case table as CSV"
)
@click.option(
    "--json", "json_path", type=click.Path(dir_okay=False, writable=True), help="write the per-case table as JSON"
)
@click.option("--table", default=None, help="a series instead of the per-case table (e.g. stress_strain)")
@url_option
@token_option
def results(study_id, csv_path, json_path, table, url, token):
    """Fetch a study's results (one row per case, units in the headers); CSV on stdout by default."""
    with Client(url, token=token) as c:
        with _client_errors(c):
            if csv_path:
                with open(csv_path, "w") as f:
                    f.write(c.csv(study_id, table))
            if json_path:
                dump_json(c.table(study_id, table), json_path)
            if not csv_path and not json_path:
                click.echo(c.csv(study_id, table), nl=False)


LIST_OPTIONS = ("candidates", "holdout")


def _option_value(key: str, text: str):
    """A --option value: JSON where it parses (numbers, lists, objects, true/false/null), else the text;
    ``candidates`` and ``holdout`` also take a comma list."""
    try:
        value = json.loads(text)
    except ValueError:
        value = text
    if key in LIST_OPTIONS and not isinstance(value, list):
        return [t.strip() for t in text.split(",") if t.strip()]
    return value


def diagnosis_options(pairs: tuple[str, ...], calibrate: tuple[str, ...]) -> dict:
    """Options from ``--option key=value`` (``fixed.particles=120`` sets one fixed parameter) and
    ``--calibrate name=low,high``."""
    options: dict = {}
    for pair in pairs:
        key, eq, value = pair.partition("=")
        key = key.strip()
        if not eq or not key:
            raise click.BadParameter(f"expected KEY=VALUE, got {pair!r}", param_hint="--option")
        head, dot, sub = key.partition(".")
        if dot:
            if not isinstance(options.setdefault(head, {}), dict):
                raise click.BadParameter(f"{head} is set as a value and as {key}", param_hint="--option")
            options[head][sub] = _option_value(sub, value.strip())
        else:
            options[key] = _option_value(key, value.strip())
    for item in calibrate:
        name, eq, bounds = item.partition("=")
        try:
            low, high = (float(b) for b in bounds.split(","))
        except ValueError:
            raise click.BadParameter(f"expected NAME=LOW,HIGH, got {item!r}", param_hint="--calibrate") from None
        if not eq or not name.strip():
            raise click.BadParameter(f"expected NAME=LOW,HIGH, got {item!r}", param_hint="--calibrate")
        options.setdefault("calibrate", {})[name.strip()] = [low, high]
    return options


@click.command("submit-diagnosis")
@click.argument("measured", type=click.Path(exists=True, dir_okay=False, allow_dash=True))
@click.option(
    "--option",
    "pairs",
    multiple=True,
    metavar="KEY=VALUE",
    help="a diagnosis option: seeds=3, samples=16, candidates=a,b, holdout=T2, fixed.particles=120 (repeatable)",
)
@click.option(
    "--calibrate",
    multiple=True,
    metavar="NAME=LOW,HIGH",
    help="calibrate this baseline parameter within bounds, SI (repeatable; default modulus=1e3,1e5)",
)
@click.option(
    "--format",
    "fmt",
    type=click.Choice(["csv", "json"]),
    default=None,
    help="how MEASURED is written (default: its extension; '-' reads stdin)",
)
@click.option("--device", default=None, help="run only on a worker of this device: cpu, cuda or cuda:N (default: any)")
@click.option("--wait", is_flag=True, help="wait for the diagnosis to finish, with a progress bar")
@click.option("--timeout", default=None, type=float, help="with --wait: give up after this many seconds")
@url_option
@token_option
def submit_diagnosis(measured, pairs, calibrate, fmt, device, wait, timeout, url, token):
    """Submit measured curves (MEASURED.csv or .json, units in the header) for a diagnosis; prints its id."""
    from pathlib import Path

    options = diagnosis_options(pairs, calibrate)
    source = sys.stdin.read() if measured == "-" else Path(measured)
    with Client(url, token=token) as c:
        with _client_errors(c):
            did = c.submit_diagnosis(source, options, format=fmt, device=device)
        click.echo(did)
        if wait:
            try:
                with _client_errors(c):
                    d = c.wait_diagnosis(
                        did, timeout=timeout, progress=sys.stderr.isatty() or bool(os.environ.get("GELSWEEP_PROGRESS"))
                    )
            except TimeoutError as e:
                raise click.ClickException(str(e)) from None
            found = (d.get("result") or {}).get("cause") if d["status"] == "done" else d.get("error")
            click.echo(f"{did}: {d['status']} ({found or 'no cause justified'})", err=True)
            if d["status"] != "done":
                sys.exit(1)


@click.command("diagnosis-status")
@click.argument("diagnosis_id")
@url_option
@token_option
def diagnosis_status(diagnosis_id, url, token):
    """Print a diagnosis' status, progress and, when done, its finding (cause, parameters, errors) as JSON."""
    with Client(url, token=token) as c:
        with _client_errors(c):
            d = c.diagnosis(diagnosis_id)
    keep = (
        "id",
        "status",
        "progress",
        "progress_message",
        "source",
        "device",
        "attempts",
        "error",
        "report_error",
        "created_at",
        "started_at",
        "finished_at",
        "wall_time_s",
    )
    out = {k: d.get(k) for k in keep}
    r = d.get("result") or {}
    if r:
        out["finding"] = {
            k: r.get(k) for k in ("cause", "parameters", "baseline_error", "extended_error", "heldout_gain")
        }
    out["links"] = {k: f"{c.url}{v}" for k, v in (d.get("links") or {}).items()}
    click.echo(json.dumps(out, indent=1))


PG_DUMP_HINT = (
    "the store is PostgreSQL: back it up with its own tool, from a machine that reaches it:\n"
    "  pg_dump --format=custom --file {out} '{url}'\n"
    "and restore into an empty database with: pg_restore --dbname '<url>' {out}"
)


@click.command()
@click.argument("out", type=click.Path(dir_okay=False, path_type=str))
@db_option
@click.option("--force", is_flag=True, help="overwrite OUT if it exists")
def backup(out, database_url, force):
    """Copy the SQLite store to OUT while the server runs (SQLite's online backup); PostgreSQL: prints the pg_dump command.

    Copying the .db file of a running server is not a backup: it misses what is still in the
    write-ahead log and may catch a page mid-write. The online backup copies a consistent
    snapshot, page by page, while readers and writers go on.
    """
    import sqlite3
    from pathlib import Path

    from sqlalchemy.engine import make_url

    url = make_url(_settings(None, database_url).database_url)
    if url.get_backend_name() == "postgresql":
        shown = url.set(drivername="postgresql").render_as_string(hide_password=True)
        click.echo(PG_DUMP_HINT.format(out=out, url=shown), err=True)
        sys.exit(2)
    if url.get_backend_name() != "sqlite" or not url.database or url.database == ":memory:":
        raise click.UsageError(
            f"backup works on a SQLite file or prints pg_dump's command for PostgreSQL; the store is {url.get_backend_name()}"
        )
    src_path = Path(url.database)
    if not src_path.is_file():
        raise click.ClickException(f"no SQLite store at {src_path}")
    target = Path(out)
    if target.exists() and not force:
        raise click.ClickException(f"{target} exists (--force overwrites it)")
    part = target.with_name(target.name + ".part")
    part.unlink(missing_ok=True)
    src = sqlite3.connect(src_path, timeout=30)
    dst = sqlite3.connect(part)
    try:
        with dst:
            # one step: a single read transaction, so the copy is one consistent snapshot; in WAL mode
            # (the store's) the server's writers go on meanwhile (copied in steps, a write by another
            # connection would restart the copy, and a busy server might never let it finish)
            src.backup(dst)
        ok = dst.execute("PRAGMA integrity_check").fetchone()[0]
    finally:
        dst.close()
        src.close()
    if ok != "ok":
        part.unlink(missing_ok=True)
        raise click.ClickException(f"the copy failed its integrity check: {ok}")
    part.replace(target)  # OUT is a whole copy or absent, never half written
    click.echo(f"backed up {src_path} to {target} ({target.stat().st_size} bytes)", err=True)


def _manage(name: str, doc: str, call, say):
    @click.command(name, help=doc)
    @click.argument("study_id")
    @url_option
    @token_option
    def command(study_id, url, token):
        with Client(url, token=token) as c:
            with _client_errors(c):
                out = call(c, study_id)
        click.echo(json.dumps(out, indent=1))
        click.echo(say(out), err=True)

    return command


cancel = _manage(
    "cancel",
    "Cancel a study: its queued cases are not run, its running ones are dropped (results discarded).",
    Client.cancel,
    lambda o: f"study {o['id']}: {o['cancelled']} cases cancelled; status {o['status']}",
)
rerun = _manage(
    "rerun",
    "Queue a study's failed cases again.",
    Client.rerun,
    lambda o: f"study {o['id']}: {o['requeued']} failed cases queued again; status {o['status']}",
)
delete = _manage(
    "delete",
    "Delete a study, its cases and their results.",
    Client.delete,
    lambda o: f"study {o['id']} deleted with its {o['deleted_cases']} cases",
)


def register(group: click.Group) -> None:
    """Add the service commands to the ``gelsweep`` group."""
    for cmd in (
        serve,
        worker,
        wait_for_db,
        submit,
        status,
        results,
        cancel,
        rerun,
        delete,
        submit_diagnosis,
        diagnosis_status,
        backup,
    ):
        group.add_command(cmd)


@click.group()
def main() -> None:
    """gelsweep service commands (also available as `gelsweep ...`)."""


register(main)
