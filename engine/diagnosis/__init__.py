"""Measured data → what the model gets wrong (calibration, residual patterns, candidate causes).

Public interface (used by the CLI ``gelsweep diagnose`` and the API's ``POST /diagnoses``):

- :func:`gelsweep.engine.diagnosis.measured.load_measured` / ``parse_measured``: measured curves
  with units → :class:`MeasuredSet` (SI inside).
- :class:`DiagnosisOptions`: what to calibrate, which candidates to try, budget.
- :func:`run_diagnosis` ``(measured, options, device, progress) -> dict``: the content of
  ``diagnosis.json`` (``cause``, ``parameters``, ``baseline_error``, ``extended_error``,
  ``heldout_gain``, ``candidates``, plus ``baseline``, ``patterns``, ``curves``, and ``limits``:
  what the model cannot follow, engine/diagnosis/limits.py).
- :func:`write_report` ``(result, out_dir) -> list[Path]``: ``diagnosis.json``,
  ``report.md`` and its plots.
"""

from .options import DiagnosisOptions

__all__ = ["DiagnosisOptions", "run_diagnosis", "write_report"]


def run_diagnosis(
    measured, options: DiagnosisOptions, device: str = "cpu", progress=None, simulate=None, partial=None
) -> dict:
    """Calibrate, find the misfit patterns, try the candidate causes; returns diagnosis.json's content.

    ``simulate`` replaces the engine (a callable of a job list, see analysis.Simulate);
    ``partial`` receives the results known so far after each batch (staged strategy).
    """
    from .analysis import run_diagnosis as _run
    from .limits import fit_within_reach, unreached

    # a measured curve past what the model can follow is fitted over the range it can, and
    # the result says what was left out and where the simulations fell short (``limits``)
    measured, notes = fit_within_reach(measured, options)
    if options.strategy == "staged":  # the staged search uses the filter's helpers, so it is picked here
        from .analysis import EngineSimulator
        from .staged import run_staged

        options.check()
        sim = simulate or EngineSimulator(options.scenario, device)
        result = run_staged(measured, options, sim, progress, partial)
    else:
        result = _run(measured, options, device=device, progress=progress, simulate=simulate, partial=partial)
    result["limits"] = notes + unreached(result)
    return result


def write_report(result: dict, out_dir):
    """Write diagnosis.json, report.md and plots into ``out_dir``; returns the paths written."""
    from .report import write_report as _write

    return _write(result, out_dir)
