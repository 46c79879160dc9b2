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
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=_json_default))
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


def _json_default(o):
    try:
        import numpy as np

        if isinstance(o, np.generic):
            return o.item()
    except ImportError:  # pragma: no cover
        pass
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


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


@main.command("run")
@click.argument("scenario")
@click.option("--set", "sets", multiple=True, metavar="NAME=VALUE", help="fix a parameter (repeatable)")
@click.option("--sweep", "sweeps", multiple=True, metavar="NAME=V1,V2,...", help="sweep a parameter (repeatable; axes form a grid)")
@click.option("--seeds", default=1, show_default=True, type=click.IntRange(1, 10000), help="random packings per parameter set")
@click.option("--first-seed", default=0, show_default=True, type=int, help="seed of the first packing")
@click.option("--device", default="cpu", show_default=True, type=click.Choice(["cpu", "cuda"]), help="where the batch runs")
@click.option("--out", "out", required=True, type=click.Path(file_okay=False, path_type=Path), help="output folder")
@click.option("--quiet", is_flag=True, help="no progress bar")
def run_cmd(scenario, sets, sweeps, seeds, first_seed, device, out, quiet):
    """Run every case of SCENARIO's sweep as ONE batch; write summary.json, CSVs and plots to OUT."""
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
    except ParamError as e:
        click.echo(f"error: parameter {e.field}: {e.reason}", err=True)
        sys.exit(2)
    if device == "cuda":
        import warp as wp

        if not wp.is_cuda_available():
            click.echo("error: parameter device: no CUDA device available", err=True)
            sys.exit(2)
    click.echo(f"{sc.name}: {len(cases)} case(s) in one batch on {device}", err=True)
    from tqdm import tqdm

    bar = tqdm(total=1000, disable=quiet, unit="‰", bar_format="{l_bar}{bar}| {elapsed}<{remaining} {postfix}", file=sys.stderr)

    def progress(frac: float, msg: str) -> None:
        bar.n = int(1000 * min(max(frac, 0.0), 1.0))
        bar.set_postfix_str(msg, refresh=False)
        bar.refresh()

    results = sc.run(cases, device=device, progress=progress)
    progress(1.0, "done")
    bar.close()
    write_outputs(sc, results, out, [n for n, _ in sweep_axes])
    n_fail = sum(r.status != "done" for r in results)
    click.echo(f"wrote {out}/summary.json ({len(results) - n_fail} done, {n_fail} failed)", err=True)
    for r in results:
        if r.status != "done":
            click.echo(f"  case {r.id} failed: {r.error}", err=True)


def _register_service() -> None:
    try:
        from api.cli import register
    except ImportError:
        return
    register(main)


_register_service()

if __name__ == "__main__":  # pragma: no cover
    main()
