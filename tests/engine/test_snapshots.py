"""Snapshots for ParaView: VTK files read back with meshio, results unchanged by taking them."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pytest
from dem_helpers import TINY_SYRINGE

from gelsweep.engine import scenarios, snapshots
from gelsweep.engine.scenarios import Case

meshio = pytest.importorskip("meshio", reason="the vtk extra (pip install -e '.[test]')")

SC = scenarios.get("compression")
TINY = dict(width=4e-3, height=3e-3, platen_speed=2e-3, max_strain=0.03, strain_increment=2e-3)


def cases():
    return [Case("a", SC.validate({**TINY, "cor": 0.3}), 1), Case("b", SC.validate({**TINY, "cor": 0.8}), 2)]


def test_snapshots_leave_results_bit_identical_and_open_in_a_reader(tmp_path):
    plain = SC.run(cases())
    with snapshots.recording(snapshots.SnapshotRequest(every=5, folder=tmp_path)):
        snapped = SC.run(cases())
    for r0, r1 in zip(plain, snapped):
        assert r0.status == r1.status == "done", (r0.error, r1.error)
        np.testing.assert_array_equal(r0.series["stress_strain"]["stress_Pa"], r1.series["stress_strain"]["stress_Pa"])
        np.testing.assert_array_equal(r0.series["stress_strain"]["strain"], r1.series["stress_strain"]["strain"])
        for k, v in r0.metrics.items():
            if k not in ("wall_time_s", "batch_wall_time_s"):
                assert r1.metrics[k] == v or (v != v and r1.metrics[k] != r1.metrics[k]), k
    for r in snapped:
        pvd = tmp_path / f"case_{r.id}" / "particles.pvd"
        files = [ds.get("file") for ds in ET.parse(pvd).getroot().iter("DataSet")]
        samples = len(r.series["stress_strain"]["strain"])
        # one file at each 5th sample point (0, 5, 10, ...) and one of the end state, unless
        # the case stopped in the chunk of its last snapshot (then that one is the end state)
        assert len(range(0, samples, 5)) <= len(files) <= len(range(0, samples, 5)) + 1, (files, samples)
        series = snapshots.read_series(pvd)
        times = [t for t, _ in series]
        assert times == sorted(times) and times[0] > 0
        last = series[-1][1]
        # the end state holds every disc the case kept, with its fields in SI units
        assert len(last.points) == r.metrics["particle_count"]
        assert last.points.shape[1] == 3 and np.all(last.points[:, 2] == 0)
        assert set(last.point_data) >= {
            "radius_m",
            "velocity_m_per_s",
            "contact_force_N",
            "contact_force_magnitude_sum_N",
            "contacts",
        }
        radii = last.point_data["radius_m"]
        assert np.all(
            (radii > 0.2e-3 * 0.8 * 0.99) & (radii < 0.2e-3 * 1.2 * 1.06)
        )  # radius 0.2 mm ± 20 %, floaters grown ≤ 5 %
        assert last.point_data["contact_force_N"].shape == (len(last.points), 3)
        assert np.any(last.point_data["contact_force_magnitude_sum_N"] > 0)  # loaded by the platen


def test_no_request_reads_nothing(monkeypatch):
    # off: no recorder is made, so no device array is read for snapshots
    assert snapshots.active() is None
    monkeypatch.setattr(snapshots.Recorder, "__init__", lambda *a, **k: pytest.fail("recorder made without a request"))
    assert SC.run(cases()[:1])[0].status == "done"


def test_animation_of_a_case(tmp_path):
    with snapshots.recording(snapshots.SnapshotRequest(every=4, folder=tmp_path)):
        SC.run(cases()[:1])
    out = snapshots.animate(tmp_path / "case_a" / "particles.pvd", tmp_path / "case_a" / "animation")
    assert out.exists() and out.stat().st_size > 1000
    if out.suffix == ".gif":
        from PIL import Image

        with Image.open(out) as im:
            assert im.n_frames == len(snapshots.read_series(tmp_path / "case_a" / "particles.pvd"))


def test_every_must_be_positive():
    from gelsweep.engine.params import ParamError

    with pytest.raises(ParamError, match="snapshots"):
        snapshots.SnapshotRequest(every=0, folder=".")


def test_extrusion_snapshots_leave_results_unchanged(tmp_path):
    # the capture is generic: any world's particles are in the batch state; extrusion's
    # sample points are its force samples (a CPU-sized syringe, as in test_extrusion.py)
    ex = scenarios.get("extrusion")
    tiny = dict(TINY_SYRINGE)
    c = Case("x", ex.validate(tiny), 1)
    plain = ex.run([c])[0]
    with snapshots.recording(snapshots.SnapshotRequest(every=10, folder=tmp_path)):
        snapped = ex.run([c])[0]
    assert plain.status == snapped.status == "done", (plain.error, snapped.error)
    for name, table in plain.series.items():
        for col, values in table.items():
            np.testing.assert_array_equal(values, snapped.series[name][col], err_msg=f"{name}.{col}")
    series = snapshots.read_series(tmp_path / "case_x" / "particles.pvd")
    assert len(series) >= 2
    assert all(len(m.points) == len(m.point_data["radius_m"]) > 0 for _, m in series)


def test_run_command_writes_snapshots_and_an_animation(tmp_path):
    from click.testing import CliRunner

    from gelsweep.engine.cli import main

    sets = [a for k, v in TINY.items() for a in ("--set", f"{k}={v}")]
    r = CliRunner().invoke(
        main,
        ["run", "compression", *sets, "--sweep", "cor=0.3,0.8", "--snapshots", "3", "--quiet", "--out", str(tmp_path)],
    )
    assert r.exit_code == 0, r.output
    for cid in ("0000", "0001"):
        series = snapshots.read_series(tmp_path / "snapshots" / f"case_{cid}" / "particles.pvd")
        assert len(series) >= 5 and len(series[-1][1].points) > 0
    anim = list((tmp_path / "snapshots" / "case_0000").glob("animation.*"))
    assert len(anim) == 1 and "animation of case 0000" in r.output


def test_run_command_without_meshio_stops_before_running(tmp_path, monkeypatch):
    import sys

    from click.testing import CliRunner

    from gelsweep.engine.cli import EXIT_BAD_INPUT, main

    monkeypatch.setitem(sys.modules, "meshio", None)  # import meshio raises ImportError
    r = CliRunner().invoke(main, ["run", "compression", "--snapshots", "3", "--quiet", "--out", str(tmp_path / "o")])
    assert r.exit_code == EXIT_BAD_INPUT and "parameter snapshots" in r.output and "gelsweep[vtk]" in r.output
    assert not (tmp_path / "o").exists()


def test_run_command_takes_the_spec_files_snapshots_field(tmp_path):
    """`gelsweep run SPEC.yaml` honours the spec's `snapshots: N`, as the service does; a scenario
    without sample points refuses it before running (exit 2, the field's path)."""
    import yaml
    from click.testing import CliRunner

    from gelsweep.engine.cli import EXIT_BAD_INPUT, main

    spec = tmp_path / "s.yaml"
    spec.write_text(yaml.safe_dump({"scenario": "compression", "base": {**TINY, "cor": 0.5}, "snapshots": 3}))
    r = CliRunner().invoke(main, ["run", str(spec), "--quiet", "--out", str(tmp_path / "o")])
    assert r.exit_code == 0, r.output
    series = snapshots.read_series(tmp_path / "o" / "snapshots" / "case_0000" / "particles.pvd")
    assert len(series) >= 2 and len(series[-1][1].points) > 0
    spec.write_text(yaml.safe_dump({"scenario": "repose", "snapshots": 3}))
    r = CliRunner().invoke(main, ["run", str(spec), "--quiet", "--out", str(tmp_path / "r")])
    assert r.exit_code == EXIT_BAD_INPUT and "error: spec snapshots:" in r.output, r.output
    assert not (tmp_path / "r").exists()
