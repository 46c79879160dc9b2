"""``gelsweep`` command line: run a sweep as one batch, list a scenario's parameters.

The service commands (serve, worker, submit, status, results) are added by
``api.cli`` when the service is installed; the engine itself needs none of it.
"""

from __future__ import annotations

import csv
import itertools
import json
import sys
from pathlib import Path

import click

from .jsonsafe import plain
from .params import ParamError

__all__ = ["main", "expand_cli_cases", "write_outputs"]


def _split_assign(text: str, opt: str) -> tuple[str, str]:
    if "=" not in text:
        raise click.BadParameter(f"expected NAME=VALUE, got {text!r}", param_hint=opt)
    name, value = text.split("=", 1)
    return name.strip(), value.strip()


def expand_cli_cases(scenario, sets: dict[str, str], sweeps: list[tuple[str, list[str]]], seeds: int, first_seed: int = 0):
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
    for name, cols in scenario.series_columns.items():
        fname = "curves.csv" if name == "stress_strain" else f"{name}.csv"
        with (out / fname).open("w", newline="") as f:
            wtr = csv.writer(f)
            wtr.writerow(["case_id", *cols])
            for r in results:
                s = r.series.get(name)
                if not s:
                    continue
                for row in zip(*[s[c] for c in cols]):
                    wtr.writerow([r.id, *row])
    from .plots import plot_results

    plot_results(scenario, results, out, swept)
    report = getattr(scenario, "write_report", None)
    if report is not None:
        report(results, out, swept)


@click.group()
@click.version_option(package_name="gelsweep")
def main() -> None:
    """gelsweep: batched 2D DEM of hydrogel bioinks, and a sweep service."""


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
    "--jobs", default=1, show_default=True, type=click.IntRange(1, 1024),
    help="CPU: split each batch into this many sub-batches run side by side, one process each (same results bit for bit)",
)


# exit codes of run and diagnose (docs/results.md): 0 every case done; 1 an unexpected error;
# 2 bad input (a parameter, option, measured file or device), nothing run; 3 (run) one case
# or more failed: the outputs are written, the failed cases flagged in summary.json
EXIT_BAD_INPUT = 2
EXIT_CASES_FAILED = 3


def _check_jobs(device: str, jobs: int) -> None:
    if jobs > 1 and device != "cpu":
        click.echo("error: parameter jobs: sub-batches in several processes are for --device cpu (one GPU runs one batch best)", err=True)
        sys.exit(EXIT_BAD_INPUT)


def _check_device(device: str) -> None:
    """Stop before any work when --device cuda has no CUDA device to run on."""
    if device == "cuda":
        import warp as wp

        from . import solver  # noqa: F401  (its Warp settings: no start-up banner)

        if not wp.is_cuda_available():
            click.echo("error: parameter device: no CUDA device available", err=True)
            sys.exit(EXIT_BAD_INPUT)


@main.command("run")
@click.argument("scenario")
@click.option("--set", "sets", multiple=True, metavar="NAME=VALUE", help="fix a parameter (repeatable)")
@click.option("--sweep", "sweeps", multiple=True, metavar="NAME=V1,V2,...", help="sweep a parameter (repeatable; axes form a grid)")
@click.option("--seeds", default=1, show_default=True, type=click.IntRange(1, 10000), help="random packings per parameter set")
@click.option("--first-seed", default=0, show_default=True, type=int, help="seed of the first packing")
@click.option("--device", default="cpu", show_default=True, type=click.Choice(["cpu", "cuda"]), help="where the batch runs")
@jobs_option
@click.option("--out", "out", required=True, type=click.Path(file_okay=False, path_type=Path), help="output folder")
@click.option("--quiet", is_flag=True, help="no progress bar")
def run_cmd(scenario, sets, sweeps, seeds, first_seed, device, jobs, out, quiet):
    """Run every case of SCENARIO's sweep as ONE batch (on CPU, --jobs sub-batches side by side); write summary.json, CSVs and plots to OUT."""
    from . import scenarios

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
        from .genesis import check_batch_memory, physical_memory

        check_batch_memory([sc.implied_particles(c.params) for c in cases], cases[0].params, physical_memory(), "this machine's memory")
    except ParamError as e:
        click.echo(f"error: parameter {e.field}: {e.reason}", err=True)
        sys.exit(EXIT_BAD_INPUT)
    _check_device(device)
    _check_jobs(device, jobs)
    from .scenarios.parallel import deal, run_split

    n_groups = len(deal(len(cases), jobs))
    where = "one batch" if n_groups == 1 else f"{n_groups} sub-batches side by side"
    click.echo(f"{sc.name}: {len(cases)} case(s) in {where} on {device}", err=True)
    from tqdm import tqdm

    bar = tqdm(total=1000, disable=quiet, unit="‰", bar_format="{l_bar}{bar}| {elapsed}<{remaining} {postfix}", file=sys.stderr)

    def progress(frac: float, msg: str) -> None:
        bar.n = int(1000 * min(max(frac, 0.0), 1.0))
        bar.set_postfix_str(msg, refresh=False)
        bar.refresh()

    results = run_split(sc.name, cases, device, jobs, progress)
    progress(1.0, "done")
    bar.close()
    write_outputs(sc, results, out, [n for n, _ in sweep_axes])
    n_fail = sum(r.status != "done" for r in results)
    click.echo(f"wrote {out}/summary.json ({len(results) - n_fail} done, {n_fail} failed)", err=True)
    for r in results:
        if r.status != "done":
            click.echo(f"  case {r.id} failed: {r.error}", err=True)
    if n_fail:
        sys.exit(EXIT_CASES_FAILED)


@main.command("diagnose")
@click.argument("measured", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.option("--scenario", default="compression", show_default=True, help="scenario the measured curves come from")
@click.option("--set", "sets", multiple=True, metavar="NAME=VALUE", help="hold a scenario parameter fixed (repeatable)")
@click.option("--calibrate", "calibrate", multiple=True, metavar="NAME=LOW,HIGH", help="baseline parameter to calibrate within bounds (repeatable; default modulus=1e3,1e5)")
@click.option("--candidates", default="", metavar="A,B,...", help="candidate causes to try (default: all; see --list-candidates)")
@click.option("--holdout", "holdout", multiple=True, metavar="TEST_ID", help="hold this test out of the fit (repeatable; default: the middle-rate test of three or more)")
@click.option("--seeds", default=2, show_default=True, type=click.IntRange(1, 64), help="packings averaged per simulated curve")
@click.option("--samples", default=12, show_default=True, type=click.IntRange(2, 4096), help="parameter samples per model and iteration")
@click.option("--iterations", default=3, show_default=True, type=click.IntRange(1, 50), help="calibration iterations (one engine batch each)")
@click.option("--first-seed", default=0, show_default=True, type=int, help="first packing seed of the analysis")
@click.option("--device", default="cpu", show_default=True, type=click.Choice(["cpu", "cuda"]), help="where the batches run")
@jobs_option
@click.option("--out", "out", required=True, type=click.Path(file_okay=False, path_type=Path), help="report folder")
@click.option("--quiet", is_flag=True, help="no progress bar")
def diagnose_cmd(measured, scenario, sets, calibrate, candidates, holdout, seeds, samples, iterations, first_seed, device, jobs, out, quiet):
    """Calibrate against MEASURED curves (CSV/JSON, units in the header), name what the model misses and why.

    Writes OUT/diagnosis.json, OUT/report.md (with plots) and OUT/curves.csv.
    """
    from .diagnosis import DiagnosisOptions, run_diagnosis, write_report
    from .diagnosis.analysis import EngineSimulator
    from .diagnosis.measured import MeasuredDataError, load_measured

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
        opts = DiagnosisOptions(scenario=scenario, fixed=fixed, calibrate=cal or DiagnosisOptions().calibrate,
                                candidates=tuple(x.strip() for x in candidates.split(",") if x.strip()) or None,
                                seeds=seeds, samples=samples, iterations=iterations, holdout=tuple(holdout), seed_offset=first_seed).check()
    except ParamError as e:
        click.echo(f"error: parameter {e.field}: {e.reason}", err=True)
        sys.exit(EXIT_BAD_INPUT)
    from tqdm import tqdm

    bar = tqdm(total=1000, disable=quiet, unit="‰", bar_format="{l_bar}{bar}| {elapsed}<{remaining} {postfix}", file=sys.stderr)

    def progress(frac: float, msg: str) -> None:
        bar.n = int(1000 * min(max(frac, 0.0), 1.0))
        bar.set_postfix_str(msg, refresh=False)
        bar.refresh()

    try:
        result = run_diagnosis(ms, opts, device=device, progress=progress, simulate=EngineSimulator(scenario, device, jobs) if jobs > 1 else None)
    except ParamError as e:
        bar.close()
        click.echo(f"error: parameter {e.field}: {e.reason}", err=True)
        sys.exit(EXIT_BAD_INPUT)
    bar.close()
    write_report(result, out)
    cause = result["cause"] or "none (no extension justified)"
    click.echo(f"cause: {cause}; held-out error {result['baseline_error']:.1%} -> {result['extended_error']:.1%}; wrote {out}/report.md", err=True)


def _register_service() -> None:
    try:
        from api.cli import register
    except ImportError:
        return
    register(main)


_register_service()

if __name__ == "__main__":  # pragma: no cover
    main()
