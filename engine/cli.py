"""The engine's commands: run a sweep in batches, list a scenario's parameters, diagnose measured curves.

``gelsweep`` (api/console.py) adds the service's commands (serve, worker, submit, status, ...) to
these; the engine imports nothing of the service. ``python -m gelsweep.engine.cli`` runs these alone.
"""

from __future__ import annotations

import csv
import itertools
import json
import os
import sys
from pathlib import Path

import click

from .diagnosis.commands import preset_option, synthesize_cmd
from .jsonsafe import plain
from .params import ParamError

__all__ = ["main", "expand_cli_cases", "write_outputs"]


def _split_assign(text: str, opt: str) -> tuple[str, str]:
    if "=" not in text:
        raise click.BadParameter(f"expected NAME=VALUE, got {text!r}", param_hint=opt)
    name, value = text.split("=", 1)
    return name.strip(), value.strip()


def expand_cli_cases(
    scenario, sets: dict[str, str], sweeps: list[tuple[str, list[str]]], seeds: int, first_seed: int = 0
):
    """Grid of the sweep axes × seeds → list of Case, every value validated (ParamError on bad input)."""
    from .scenarios import Case

    names = [n for n, _ in sweeps]
    for n, vals in sweeps:
        if not vals:
            raise ParamError(n, "sweep axis is empty")
    cases = []
    combos = list(itertools.product(*[v for _, v in sweeps])) if sweeps else [()]
    k = 0
    for combo in combos:
        values = dict(sets)
        values.update(dict(zip(names, combo)))
        params = scenario.validate(values)
        for s in range(seeds):
            cases.append(Case(f"{k:04d}", params, first_seed + s))
            k += 1
    return cases


def write_outputs(scenario, results, out: Path, swept: list[str]) -> None:
    """summary.json, one CSV per series (units in the column names) and a plot."""
    out.mkdir(parents=True, exist_ok=True)
    summary = {
        "scenario": scenario.name,
        "swept": swept,
        "cases": [
            {"id": r.id, "params": r.params, "seed": r.seed, "status": r.status, "error": r.error, "metrics": r.metrics}
            for r in results
        ],
    }
    (out / "summary.json").write_text(json.dumps(plain(summary), indent=2, allow_nan=False))  # NaN → null: strict JSON
    for name, declared in scenario.series_columns.items():
        fname = "curves.csv" if name == "stress_strain" else f"{name}.csv"
        # a column some cases add to a series (a bonded compression's bonds_broken) follows the declared ones
        cols = list(declared)
        for r in results:
            cols += [c for c in r.series.get(name, {}) if c not in cols]
        with (out / fname).open("w", newline="") as f:
            wtr = csv.writer(f)
            wtr.writerow(["case_id", *cols])
            for r in results:
                s = r.series.get(name)
                if not s:
                    continue
                n = min(len(s[c]) for c in cols if c in s)
                for i in range(n):
                    wtr.writerow([r.id, *[s[c][i] if c in s else "" for c in cols]])
    from .plots import plot_results

    plot_results(scenario, results, out, swept)
    report = getattr(scenario, "write_report", None)
    if report is not None:
        report(results, out, swept)


SERVICE_NOTE = (
    "The service's commands (serve, worker, submit, status, results, ...) are in `gelsweep`, "
    "with the service's dependencies installed: pip install 'gelsweep[service]'."
)


class EngineGroup(click.Group):
    """The engine's command group; a command it lacks is answered with where the service's are."""

    def resolve_command(self, ctx, args):
        try:
            return super().resolve_command(ctx, args)
        except click.UsageError as e:
            if args and not args[0].startswith("-") and args[0] not in self.commands:
                raise click.UsageError(f"{e.message} {SERVICE_NOTE}", ctx) from None
            raise


@click.group(cls=EngineGroup, epilog=SERVICE_NOTE)
@click.version_option(package_name="gelsweep")
def main() -> None:
    """gelsweep engine: batched 2D DEM of hydrogel bioinks (run, params, diagnose)."""


@main.command("params")
@click.argument("scenario")
@click.option("--json", "as_json", is_flag=True, help="print as JSON")
def params_cmd(scenario: str, as_json: bool) -> None:
    """List SCENARIO's parameters with units, defaults and bounds."""
    from . import scenarios

    try:
        sc = scenarios.get(scenario)
    except scenarios.UnknownScenario as e:
        raise click.UsageError(str(e)) from None
    if as_json:
        click.echo(json.dumps(sc.describe(), indent=2))
        return
    click.echo(f"{sc.name}: {sc.description}\n")
    rows = [(p.name, str(p.default) if p.default != "" else '""', p.unit, p.bounds_text(), p.doc) for p in sc.params]
    widths = [max(len(r[i]) for r in rows + [("name", "default", "unit", "bounds", "")]) for i in range(4)]
    head = ("name", "default", "unit", "bounds")
    click.echo("  ".join(h.ljust(w) for h, w in zip(head, widths)) + "  meaning")
    for r in rows:
        click.echo("  ".join(c.ljust(w) for c, w in zip(r[:4], widths)) + "  " + r[4])


jobs_option = click.option(
    "--jobs",
    default=None,
    type=click.IntRange(1, 1024),
    help="CPU: split each batch into this many sub-batches run side by side, one process each (same results bit "
    "for bit; default: the machine's cores on cpu, 1 on cuda)",
)


# exit codes of run and diagnose (docs/results.md): 0 every case done; 1 an unexpected error;
# 2 bad input (a parameter, option, measured file or device), nothing run; 3 (run) one case
# or more failed: the outputs are written, the failed cases flagged in summary.json
EXIT_BAD_INPUT = 2
EXIT_CASES_FAILED = 3


def _check_jobs(device: str, jobs: int) -> None:
    if jobs > 1 and device != "cpu":
        click.echo(
            "error: parameter jobs: sub-batches in several processes are for --device cpu (one GPU runs one batch best)",
            err=True,
        )
        sys.exit(EXIT_BAD_INPUT)


def _check_device(device: str) -> None:
    """Stop before any work when --device cuda has no CUDA device to run on."""
    if device == "cuda":
        import warp as wp

        from . import solver  # noqa: F401  (its Warp settings: no start-up banner)

        if not wp.is_cuda_available():
            click.echo("error: parameter device: no CUDA device available", err=True)
            sys.exit(EXIT_BAD_INPUT)


# measured throughput [particle-steps/s] (docs/performance.md): one CPU core, and an H100 by the
# batch's particles (log-log between the measured sizes); a dry run's time is their quotient
CPU_RATE = 6.0e6
CUDA_RATES = ((1021, 2.33e7), (16336, 3.50e8), (261376, 2.22e9), (1045504, 2.89e9))


def _cuda_rate(particles: int) -> float:
    import numpy as np

    n, r = np.log([p for p, _ in CUDA_RATES]), np.log([q for _, q in CUDA_RATES])
    return float(np.exp(np.interp(np.log(max(particles, 1)), n, r)))


def _spec_cases(path: Path):
    """(scenario, cases, swept axes, snapshots every [-]) of a spec file, as the service expands it."""
    from . import scenarios
    from .spec import expand, load_spec_file

    spec = load_spec_file(path)
    try:
        sc = scenarios.get(spec.scenario)
    except scenarios.UnknownScenario as e:
        from .spec import SpecError

        raise SpecError.at(["scenario"], str(e)) from None
    from .scenarios import Case

    expanded = expand(spec, sc, max_cases=1_000_000)
    return sc, [Case(f"{k:04d}", c.params, c.seed) for k, c in enumerate(expanded)], list(spec.sweep), spec.snapshots


JOURNAL = "cases.jsonl"


def _journal_line(r) -> str:
    # Python's JSON: NaN stays NaN (summary.json, the strict one, writes null), floats round-trip exactly
    return json.dumps(r.to_dict(), default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o)) + "\n"


def _read_journal(out: Path, cases) -> dict:
    """Finished results in ``out``'s journal by case id; exits 2 if one was run with other inputs."""
    from .scenarios import CaseResult

    path = out / JOURNAL
    if not path.exists():
        return {}
    by_id = {c.id: c for c in cases}
    kept = {}
    for line in path.read_text().splitlines():
        try:
            d = json.loads(line)
        except ValueError:
            continue  # the line a kill cut short: that case runs again
        c = by_id.get(d.get("id"))
        if (
            c is None
            or json.dumps(plain(c.params), sort_keys=True) != json.dumps(plain(d["params"]), sort_keys=True)
            or c.seed != d["seed"]
        ):
            click.echo(
                f"error: parameter resume: case {d.get('id')} in {path} was run with other inputs than this sweep's; use another --out",
                err=True,
            )
            sys.exit(EXIT_BAD_INPUT)
        kept[c.id] = CaseResult(**d)
    return kept


@main.command("run")
@click.argument("scenario")
@click.option("--set", "sets", multiple=True, metavar="NAME=VALUE", help="fix a parameter (repeatable)")
@click.option(
    "--sweep",
    "sweeps",
    multiple=True,
    metavar="NAME=V1,V2,...",
    help="sweep a parameter (repeatable; axes form a grid)",
)
@click.option(
    "--seeds", default=1, show_default=True, type=click.IntRange(1, 10000), help="random packings per parameter set"
)
@click.option("--first-seed", default=0, show_default=True, type=int, help="seed of the first packing")
@click.option(
    "--device", default="cpu", show_default=True, type=click.Choice(["cpu", "cuda"]), help="where the batch runs"
)
@jobs_option
@click.option(
    "--chunk",
    default=0,
    type=click.IntRange(0, None),
    metavar="N",
    help="cases per batch; each batch's results are written to OUT as it finishes (default: --jobs on cpu, every case in one batch on cuda)",
)
@click.option(
    "--out", "out", type=click.Path(file_okay=False, path_type=Path), help="output folder (required unless --dry-run)"
)
@click.option(
    "--resume", is_flag=True, help="keep the cases OUT already holds (an interrupted run's) and run only the rest"
)
@click.option(
    "--snapshots",
    default=0,
    type=click.IntRange(0, None),
    metavar="N",
    help="write each case's particles as VTK (OUT/snapshots/case_ID/particles.pvd) every N curve samples, and an animation of the first case; 0: none",
)
@click.option(
    "--dry-run",
    is_flag=True,
    help="print the cases, their particle counts and an estimate of steps and time; run nothing",
)
@click.option("--quiet", is_flag=True, help="no progress bar")
def run_cmd(scenario, sets, sweeps, seeds, first_seed, device, jobs, chunk, out, resume, snapshots, dry_run, quiet):
    """Run SCENARIO's sweep (or the study spec SCENARIO.yaml, as `gelsweep submit` sends it) in batches
    (on CPU, --jobs sub-batches side by side); write summary.json, CSVs and plots to OUT."""
    from . import scenarios

    ctx = click.get_current_context()
    as_spec = scenario.endswith((".yaml", ".yml", ".json")) or Path(scenario).is_file()
    if as_spec:
        given = [
            n
            for n in ("sets", "sweeps", "seeds", "first_seed")
            if ctx.get_parameter_source(n) == click.core.ParameterSource.COMMANDLINE
        ]
        if given:
            opt = {"sets": "set", "sweeps": "sweep", "seeds": "seeds", "first_seed": "first-seed"}[given[0]]
            click.echo(
                f"error: parameter {opt}: a spec file gives the cases (base, sweep, seeds); change them in {scenario}",
                err=True,
            )
            sys.exit(EXIT_BAD_INPUT)
        from .spec import SpecError

        try:
            sc, cases, swept, spec_snapshots = _spec_cases(Path(scenario))
        except FileNotFoundError:
            click.echo(f"error: spec: no file {scenario}", err=True)
            sys.exit(EXIT_BAD_INPUT)
        except SpecError as e:
            first = e.errors[0]
            where = ".".join(map(str, first["loc"])) or "file"
            click.echo(
                f"error: spec {where}: {first['msg']}"
                + (f" (and {len(e.errors) - 1} more)" if len(e.errors) > 1 else ""),
                err=True,
            )
            sys.exit(EXIT_BAD_INPUT)
        if ctx.get_parameter_source("snapshots") != click.core.ParameterSource.COMMANDLINE:
            snapshots = spec_snapshots  # the spec's `snapshots:`, unless --snapshots overrides it
    else:
        try:
            sc = scenarios.get(scenario)
        except scenarios.UnknownScenario as e:
            raise click.UsageError(str(e)) from None
        set_map = dict(_split_assign(s, "--set") for s in sets)
        sweep_axes = []
        for s in sweeps:
            n, v = _split_assign(s, "--sweep")
            sweep_axes.append((n, [x.strip() for x in v.split(",") if x.strip()]))
        try:
            cases = expand_cli_cases(sc, set_map, sweep_axes, seeds, first_seed)
        except ParamError as e:
            click.echo(f"error: parameter {e.field}: {e.reason}", err=True)
            sys.exit(EXIT_BAD_INPUT)
        swept = [n for n, _ in sweep_axes]
    if out is None and not dry_run:
        click.echo("error: parameter out: an output folder is required (--out DIR), except with --dry-run", err=True)
        sys.exit(EXIT_BAD_INPUT)
    if resume and out is None:
        click.echo("error: parameter resume: needs --out, the folder of the run to resume", err=True)
        sys.exit(EXIT_BAD_INPUT)
    if jobs is None:
        from .diagnosis.commands import default_jobs

        jobs = default_jobs() if device == "cpu" else 1
    _check_jobs(device, jobs)
    size = chunk or (jobs if device == "cpu" else len(cases))
    try:
        from .genesis import check_batch_memory, physical_memory

        counts = [sc.implied_particles(c.params) for c in cases]
        for i in range(0, len(cases), size):  # one batch of `size` cases is in memory at a time
            check_batch_memory(counts[i : i + size], cases[i].params, physical_memory(), "this machine's memory")
    except ParamError as e:
        click.echo(f"error: parameter {e.field}: {e.reason}", err=True)
        sys.exit(EXIT_BAD_INPUT)
    if dry_run:
        _dry_run(sc, cases, swept, device, jobs, size)
        return
    _check_device(device)
    if snapshots:
        try:
            import meshio  # noqa: F401
        except ImportError:
            click.echo("error: parameter snapshots: VTK files need meshio: pip install 'gelsweep[vtk]'", err=True)
            sys.exit(EXIT_BAD_INPUT)
    kept = _read_journal(out, cases) if resume else {}
    todo = [c for c in cases if c.id not in kept]
    out.mkdir(parents=True, exist_ok=True)
    # written afresh with the kept cases: a line a kill cut short would swallow the next one
    journal = (out / JOURNAL).open("w")
    journal.writelines(_journal_line(kept[c.id]) for c in cases if c.id in kept)
    from . import snapshots as snap
    from .scenarios.parallel import deal, run_split

    chunks = [todo[i : i + size] for i in range(0, len(todo), size)]
    n_groups = max((len(deal(len(ch), jobs)) for ch in chunks), default=1)
    where = "batches" if len(chunks) > 1 else "one batch"
    if n_groups > 1:
        where += f" of {n_groups} sub-batches side by side"
    resumed = f" ({len(kept)} kept from {out})" if resume else ""
    click.echo(f"{sc.name}: {len(todo)} case(s){resumed} in {where} on {device}", err=True)
    from tqdm import tqdm

    bar = tqdm(
        total=1000, disable=quiet, unit="‰", bar_format="{l_bar}{bar}| {elapsed}<{remaining} {postfix}", file=sys.stderr
    )

    def progress_of(k: int):
        def progress(frac: float, msg: str) -> None:
            bar.n = int(1000 * (k + min(max(frac, 0.0), 1.0)) / max(len(chunks), 1))
            bar.set_postfix_str(msg, refresh=False)
            bar.refresh()

        return progress

    request = snap.SnapshotRequest(snapshots, out / "snapshots") if snapshots else None
    try:
        with snap.recording(request):
            for k, ch in enumerate(chunks):
                # batch invariance: a case's result is the same in whichever chunk it runs
                for r in run_split(sc.name, ch, device, jobs, progress_of(k)):
                    kept[r.id] = r
                    journal.write(_journal_line(r))
                journal.flush()
                os.fsync(journal.fileno())
    except KeyboardInterrupt:
        bar.close()
        journal.close()
        click.echo(
            f"interrupted: {len(kept)} of {len(cases)} case(s) kept in {out / JOURNAL}; run again with --resume for the rest",
            err=True,
        )
        sys.exit(130)
    journal.close()
    progress_of(len(chunks))(0.0, "done")
    bar.close()
    results = [kept[c.id] for c in cases]
    write_outputs(sc, results, out, swept)
    if request is not None:
        _animate_first(request, results)
    n_fail = sum(r.status != "done" for r in results)
    click.echo(f"wrote {out}/summary.json ({len(results) - n_fail} done, {n_fail} failed)", err=True)
    for r in results:
        if r.status != "done":
            click.echo(f"  case {r.id} failed: {r.error}", err=True)
    if n_fail:
        sys.exit(EXIT_CASES_FAILED)


def _animate_first(request, results) -> None:
    """An animation of the first case that has snapshots (GIF, or MP4 where ffmpeg is)."""
    from . import snapshots as snap

    for r in results:
        pvd = snap.case_folder(request.folder, r.id) / "particles.pvd"
        if pvd.exists():
            path = snap.animate(pvd, pvd.parent / "animation")
            click.echo(f"snapshots in {request.folder}; animation of case {r.id}: {path}", err=True)
            return


def _dry_run(sc, cases, swept, device, jobs, size) -> None:
    """The cases with their particles and step limits, and the time those would take at most."""
    rows, total_ps = [], 0
    chunk_ps: dict[int, int] = {}  # particle-steps and particles per batch of ``size`` cases
    chunk_n: dict[int, int] = {}
    for k, c in enumerate(cases):
        try:
            n, steps = sc.plan(c)
        except NotImplementedError:
            n, steps = None, None
        except (ParamError, ValueError) as e:
            rows.append((c, None, None, f"fails: {e}"))
            continue
        rows.append((c, n, steps, ""))
        if n is not None:
            total_ps += n * steps
            chunk_ps[k // size] = chunk_ps.get(k // size, 0) + n * steps
            chunk_n[k // size] = chunk_n.get(k // size, 0) + n
    click.echo(f"{sc.name}: {len(cases)} case(s), swept: {', '.join(swept) or 'nothing'}")
    click.echo("case  seed  particles  steps (at most)  " + "  ".join(swept))
    for c, n, steps, note in rows:
        vals = "  ".join(f"{c.params[a]}" if c.params[a] != "" else '""' for a in swept)
        click.echo(
            f"{c.id}  {c.seed:4d}  {n if n is not None else '?':>9}  {steps if steps is not None else '?':>15}  {vals}  {note}".rstrip()
        )
    if device == "cpu":
        seconds = total_ps / (CPU_RATE * min(jobs, max(size, 1)))
        how = f"{CPU_RATE:.1e} particle-steps/s per core, {min(jobs, size)} core(s)"
    else:
        seconds = sum(ps / _cuda_rate(chunk_n[g]) for g, ps in chunk_ps.items())
        how = "an H100's measured rate at each batch's size"
    click.echo(
        f"at most {total_ps:.3g} particle-steps: about {seconds:.3g} s on {device} at {how} "
        "(docs/performance.md; a case usually ends well before its step limit)"
    )


@main.command("diagnose")
@click.argument("measured", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.option(
    "--scenario",
    default=None,
    help="scenario the measured curves come from (compression, periodic; default: the preset's, else compression)",
)
@click.option("--set", "sets", multiple=True, metavar="NAME=VALUE", help="hold a scenario parameter fixed (repeatable)")
@click.option(
    "--calibrate",
    "calibrate",
    multiple=True,
    metavar="NAME=LOW,HIGH",
    help="baseline parameter to calibrate within bounds (repeatable; default modulus=1e3,1e5)",
)
@click.option(
    "--candidates", default="", metavar="A,B,...", help="candidate causes to try (default: all; see --list-candidates)"
)
@click.option(
    "--holdout",
    "holdout",
    multiple=True,
    metavar="TEST_ID",
    help="hold this test out of the fit (repeatable; default: the middle-rate test of three or more)",
)
@click.option("--seeds", default=None, type=click.IntRange(1, 64), help="packings averaged per simulated curve [2]")
@click.option(
    "--samples",
    default=None,
    type=click.IntRange(2, 4096),
    help="filter: parameter samples per model and iteration [12]",
)
@click.option(
    "--iterations", default=None, type=click.IntRange(1, 50), help="filter: calibration iterations, one batch each [3]"
)
@click.option(
    "--strategy", default=None, type=click.Choice(["filter", "staged"]), help="search (docs/diagnosis.md) [filter]"
)
@click.option("--first-seed", default=0, show_default=True, type=int, help="first packing seed of the analysis")
@click.option(
    "--measured-packings",
    default=None,
    type=click.FloatRange(0.0, min_open=True),
    help="simulated specimens' worth of packings in each measured curve (its area over the simulated one's; "
    "synthesize: its --seeds count) [1]",
)
@click.option(
    "--device", default="cpu", show_default=True, type=click.Choice(["cpu", "cuda"]), help="where the batches run"
)
@click.option(
    "--jobs", default=None, type=click.IntRange(1, 1024), help="CPU processes per batch (default: the machine's cores)"
)
@preset_option
@click.option("--out", "out", required=True, type=click.Path(file_okay=False, path_type=Path), help="report folder")
@click.option("--quiet", is_flag=True, help="no progress bar")
def diagnose_cmd(
    measured,
    scenario,
    sets,
    calibrate,
    candidates,
    holdout,
    seeds,
    samples,
    iterations,
    strategy,
    first_seed,
    measured_packings,
    device,
    jobs,
    preset,
    out,
    quiet,
):
    """Calibrate against MEASURED curves (CSV/JSON, units in the header), name what the model misses and why.

    Writes OUT/diagnosis.json, OUT/report.md (with plots) and OUT/curves.csv; OUT/partial.json
    while it runs.
    """
    from .diagnosis import write_report
    from .diagnosis.commands import default_jobs, diagnose_options, run_diagnose, summary_line
    from .diagnosis.measured import MeasuredDataError, load_measured

    jobs = jobs or (default_jobs() if device == "cpu" else 1)
    _check_device(device)
    _check_jobs(device, jobs)

    try:
        ms = load_measured(measured)
    except MeasuredDataError as e:
        click.echo(f"error: measured data: {e}", err=True)
        sys.exit(EXIT_BAD_INPUT)
    cal = {}
    for c in calibrate:
        n, v = _split_assign(c, "--calibrate")
        try:
            lo, hi = (float(x) for x in v.split(","))
        except ValueError:
            click.echo(f"error: parameter calibrate: {n}: expected LOW,HIGH numbers, got {v!r}", err=True)
            sys.exit(EXIT_BAD_INPUT)
        cal[n] = (lo, hi)
    try:
        fixed = dict(_split_assign(s, "--set") for s in sets)  # checked and coerced by the options
        explicit = {
            "seeds": seeds,
            "samples": samples,
            "iterations": iterations,
            "strategy": strategy,
            "measured_packings": measured_packings,
        }
        names = tuple(x.strip() for x in candidates.split(",") if x.strip()) or None
        opts = diagnose_options(preset, scenario, fixed, cal, names, explicit, holdout, first_seed)
        result = run_diagnose(ms, opts, device, jobs, out, quiet)
    except ParamError as e:
        click.echo(f"error: parameter {e.field}: {e.reason}", err=True)
        sys.exit(EXIT_BAD_INPUT)
    write_report(result, out)
    for note in result.get("limits") or []:
        click.echo(f"limit: {note['message']}", err=True)  # what the model cannot follow, before the verdict
    click.echo(summary_line(result, out), err=True)


main.add_command(synthesize_cmd)

if __name__ == "__main__":  # pragma: no cover
    main()
