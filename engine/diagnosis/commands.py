"""The diagnosis's command-line pieces: ``--preset``, the diagnose run with partial results, and ``gelsweep synthesize``.

engine/cli.py registers them; they live here so the diagnosis's options stay beside it.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import click

from ..jsonsafe import plain
from ..params import ParamError

__all__ = ["preset_option", "diagnose_options", "run_diagnose", "synthesize_cmd", "default_jobs", "summary_line"]

EXIT_BAD_INPUT = 2


def default_jobs() -> int:
    """The machine's cores available to this process (the default of ``--jobs``)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


preset_option = click.option(
    "--preset",
    default=None,
    metavar="NAME",
    help="a named configuration of the simulated specimen and budget (cpu: three curves, every candidate, "
    "sized for 2 cores, minutes not hours; docs/diagnosis.md); --set and explicit options override it",
)


def _fail(msg: str) -> None:
    click.echo(f"error: {msg}", err=True)
    sys.exit(EXIT_BAD_INPUT)


def diagnose_options(preset, scenario, fixed: dict, calibrate: dict, candidates, explicit: dict, holdout, first_seed):
    """DiagnosisOptions from the preset (if any), the defaults and the options given explicitly (not None)."""
    from .options import DiagnosisOptions
    from .presets import get_preset

    kw: dict = {}
    f: dict = {}
    if preset:
        p = get_preset(preset)
        kw.update(p.options)
        f.update(p.fixed)
        scenario = scenario or kw.pop("scenario", "compression")
    kw.pop("scenario", None)
    scenario = scenario or "compression"
    f.update(fixed)
    if calibrate:
        kw["calibrate"] = calibrate
    kw.update({k: v for k, v in explicit.items() if v is not None})
    return DiagnosisOptions(
        scenario=scenario,
        fixed=f,
        candidates=candidates,
        holdout=tuple(holdout),
        seed_offset=first_seed,
        **kw,
    ).check()


def summary_line(result: dict, out) -> str:
    """The CLI's last line: the cause, its parameters with their 90 % intervals, the held-out errors."""
    cause = result["cause"] or "none (no extension justified)"
    params = result["parameters"] if result["cause"] else result["baseline"]["parameters"]
    iv = result.get("intervals") or {}
    parts = []
    for k, v in params.items():
        if not isinstance(v, float):
            continue
        lo, hi = iv.get(k, (None, None))
        parts.append(f"{k} {v:.4g}" + (f" (90 % {lo:.4g}-{hi:.4g})" if lo is not None else ""))
    base = result.get("baseline") or {}
    if "heldout_error_within_fit" in base:
        # a baseline that cannot follow the measured range: its charged error says nothing more
        before = (
            f"baseline cannot follow past strain {base['simulated_to_strain']:g} "
            f"({base['heldout_error_within_fit']:.1%} to {base['fitted_to_strain']:g})"
        )
    else:
        before = f"{result['baseline_error']:.1%}"
    return (
        f"cause: {cause}; {', '.join(parts)}; held-out error {before} -> "
        f"{result['extended_error']:.1%}; {_simulations(result)} in {result['wall_time_s']:.0f} s; "
        f"wrote {out}/report.md"
    )


def _simulations(result: dict) -> str:
    """'N simulations', with how many ran where tests shared them (EngineSimulator)."""
    n, ran = result["simulations"], result.get("simulations_run")
    return f"{n} simulations" + (f" ({ran} run)" if ran is not None and ran != n else "")


def run_diagnose(ms, opts, device: str, jobs: int, out: Path, quiet: bool) -> dict:
    """Run the diagnosis with a progress bar and OUT/partial.json rewritten after every batch; returns the result."""
    from tqdm import tqdm

    from . import run_diagnosis
    from .analysis import EngineSimulator

    out.mkdir(parents=True, exist_ok=True)
    bar = tqdm(
        total=1000, disable=quiet, unit="‰", bar_format="{l_bar}{bar}| {elapsed}<{remaining} {postfix}", file=sys.stderr
    )

    def progress(frac: float, msg: str) -> None:
        bar.n = int(1000 * min(max(frac, 0.0), 1.0))
        bar.set_postfix_str(msg, refresh=False)
        bar.refresh()

    def partial(d: dict) -> None:
        tmp = out / "partial.json.tmp"
        tmp.write_text(json.dumps(plain(d), indent=1))
        tmp.replace(out / "partial.json")  # atomic: a reader never sees half a file

    try:
        return run_diagnosis(
            ms,
            opts,
            device=device,
            progress=progress,
            simulate=EngineSimulator(opts.scenario, device, jobs),
            partial=partial,
        )
    finally:
        bar.close()


def _floats(text: str | None, name: str) -> list[float] | None:
    if text is None:
        return None
    try:
        vals = [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        _fail(f"parameter {name}: expected numbers separated by commas, got {text!r}")
    if not vals or any(v <= 0 for v in vals):
        _fail(f"parameter {name}: expected positive numbers, got {text!r}")
    return vals


@click.command("synthesize")
@click.argument("out_csv", type=click.Path(dir_okay=False, path_type=Path))
@preset_option
@click.option(
    "--set",
    "sets",
    multiple=True,
    metavar="NAME=VALUE",
    help="scenario parameter of the simulated specimen (repeatable): the hidden truth (e.g. relaxation_time=3) "
    "and the fixed parameters (SI units)",
)
@click.option("--strain-rates", default=None, metavar="R1,R2,...", help="strain rates [1/s], one test each")
@click.option(
    "--seating-stresses",
    default=None,
    metavar="S1,S2,...",
    help="seating stresses [Pa], one test each (for shear tests, --set loading=shear: the normal stress; "
    "for the periodic cell: its confining stress)",
)
@click.option("--seeds", default=None, metavar="S1,S2,...", help="packing seeds averaged per curve")
@click.option("--noise", default=None, type=click.FloatRange(0.0, 1.0), help="relative noise per point [-]")
@click.option("--max-strain", default=None, type=click.FloatRange(0.0, 0.9, min_open=True), help="largest strain [-]")
@click.option("--points", default=None, type=click.IntRange(3, 10000), help="points per curve")
@click.option("--noise-seed", default=7, show_default=True, type=int, help="seed of the noise")
@click.option("--scenario", default=None, help="compression or periodic (default: the preset's, else compression)")
@click.option(
    "--device", default="cpu", show_default=True, type=click.Choice(["cpu", "cuda"]), help="where the batch runs"
)
@click.option(
    "--jobs",
    default=None,
    type=click.IntRange(1, 1024),
    help="CPU processes (default: the machine's cores); same curves bit for bit",
)
def synthesize_cmd(
    out_csv,
    preset,
    sets,
    strain_rates,
    seating_stresses,
    seeds,
    noise,
    max_strain,
    points,
    noise_seed,
    scenario,
    device,
    jobs,
):
    """Write engine-made "measured" curves to OUT_CSV (SI units in the header), readable by `gelsweep diagnose`.

    Each test is the mean over --seeds packings of the specimen with every --set applied,
    plus --noise; diagnose it with the same --preset (and the same fixed --set, not the
    hidden truth) on packings it never uses.
    """
    from .analysis import EngineSimulator
    from .measured import write_measured_csv
    from .presets import get_preset
    from .synthetic import synthesize

    syn: dict = {"strain_rates": None, "seeds": (1000,), "noise": 0.03, "max_strain": 0.1, "points": 30}
    fixed: dict = {}
    try:
        if preset:
            p = get_preset(preset)
            syn.update(p.synthesize)
            fixed.update(p.fixed)
            scenario = scenario or p.options.get("scenario")
    except ParamError as e:
        _fail(f"parameter {e.field}: {e.reason}")
    for s in sets:
        if "=" not in s:
            _fail(f"parameter --set: expected NAME=VALUE, got {s!r}")
        k, v = s.split("=", 1)
        fixed[k.strip()] = v.strip()
    rates = _floats(strain_rates, "strain-rates")
    seats = _floats(seating_stresses, "seating-stresses")
    if rates is not None and seats is not None and len(rates) != len(seats) and min(len(rates), len(seats)) > 1:
        _fail("parameter seating-stresses: give one per strain rate, or one value for all tests")
    if rates is None and seats is None:
        rates = list(syn["strain_rates"] or [1e-3])
    n = max(len(rates or []), len(seats or []))
    tests = []
    for k in range(n):
        t: dict = {}
        if rates is not None:
            t["strain_rate"] = rates[k if len(rates) > 1 else 0]
        if seats is not None:
            t["seating_stress"] = seats[k if len(seats) > 1 else 0]
        t["id"] = "_".join(
            [
                f"rate{t['strain_rate']:g}" if "strain_rate" in t else "",
                f"seat{t['seating_stress']:g}" if "seating_stress" in t else "",
            ]
        ).strip("_")
        tests.append(t)
    seed_list = [int(x) for x in seeds.split(",")] if seeds else list(syn["seeds"])
    from .. import scenarios

    scenario = scenario or "compression"
    try:
        full = scenarios.get(scenario).validate(dict(fixed))
    except ParamError as e:
        _fail(f"parameter {e.field}: {e.reason}")
    fixed = {k: full[k] for k in fixed}
    jobs = jobs or default_jobs()
    try:
        ms = synthesize(
            fixed,
            {},
            tests,
            max_strain=float(max_strain if max_strain is not None else syn["max_strain"]),
            points=int(points or syn["points"]),
            seeds=tuple(seed_list),
            noise=float(noise if noise is not None else syn["noise"]),
            rng_seed=noise_seed,
            simulate=EngineSimulator(scenario, device, jobs if device == "cpu" else 1),
            common_packings=True,
            scenario=scenario,
        )
    except (RuntimeError, ParamError) as e:
        click.echo(f"error: {e}", err=True)
        sys.exit(1)
    # the specimen's size goes with the curves (as conditions), so diagnose simulates the same one
    for t in ms.tests:
        for k in ("width", "height", "radius", "thickness"):
            if k in fixed:
                t.conditions[k] = float(fixed[k])
    out_csv.parent.mkdir(parents=True, exist_ok=True)
    write_measured_csv(ms, out_csv)
    body = out_csv.read_text()
    given = ", ".join(f"{k}={v}" for k, v in fixed.items())
    pre = (
        f"# gelsweep synthesize{' --preset ' + preset if preset else ''}: {given}\n"
        f"# each test the mean of packings {','.join(map(str, seed_list))}, relative noise "
        f"{float(noise if noise is not None else syn['noise']):g} per point\n"
    )
    out_csv.write_text(pre + body)
    click.echo(f"wrote {out_csv}: {len(ms.tests)} tests", err=True)
