"""The CPU's contact kernel computes each pair once; it must give the same bits as computing both sides.

Reference: rows are sorted by partner index and a launch's CPU threads run in index order,
so a particle's force, torque, contact count and force sum see the same terms in the same
order whether it computes every pair itself or receives the lower partners' shares
(kernels.contact.contact_kernel). Tolerance: none, every metric and curve bit for bit.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

import gelsweep.engine.kernels.contact as kc
from gelsweep.engine import scenarios
from gelsweep.engine.scenarios import Case

SMALL = dict(width=4e-3, height=3e-3, platen_speed=2e-3, max_strain=0.03, strain_increment=2e-3)
VARIANTS = {
    "plain": {},
    "extensions": {"rolling_friction": 0.2, "relaxation_time": 0.01, "stiffness_exponent": 1.3, "adhesion": 10.0},
    "platen_friction": {"platen_friction": 0.3},
    "cohesion": {"capillary": True, "water_content": 0.02, "vdw": True},
    "bonds": {
        "mode": "unconfined",
        "bond_modulus": 3.9e3,
        "bond_tensile_strength": 100.0,
        "bond_shear_strength": 100.0,
    },
    "tatara": {"contact_law": "tatara"},
}


def _run(monkeypatch, pairs_once: bool, params) -> str:
    monkeypatch.setattr(kc, "PAIRS_ONCE_ON_CPU", pairs_once)
    res = scenarios.get("compression").run([Case("a", params, 1), Case("b", params, 2)], device="cpu")
    assert all(r.status == "done" for r in res), [r.error for r in res]
    keep = [{k: v for k, v in r.metrics.items() if "time" not in k} for r in res]
    return json.dumps([keep, [r.series for r in res]], sort_keys=True, default=str)


@pytest.mark.parametrize("variant", list(VARIANTS))
def test_pairs_once_is_bit_identical(monkeypatch, variant):
    params = scenarios.get("compression").validate({**SMALL, **VARIANTS[variant]})
    once = _run(monkeypatch, True, params)
    both = _run(monkeypatch, False, params)
    assert once == both


def test_the_cpu_gets_the_pairs_once_kernel_and_cuda_does_not():
    assert kc.contact_kernel(False, False, "cpu") is not kc.eval_contacts_plain
    assert kc.contact_kernel(False, False, "cpu", pairs_once=False) is kc.eval_contacts_plain
    assert kc.contact_kernel(True, False, "cpu", pairs_once=False) is kc.eval_contacts
    # the accumulators are left at zero for the next launch
    sc = scenarios.get("compression")
    from gelsweep.engine.scenarios.compression import CompressionBatch

    cb = CompressionBatch([sc.build(Case("a", sc.validate(SMALL), 1))], "cpu")
    cb.sim.steps(50)
    for name in ("pair_f", "pair_t", "pair_n", "pair_fsum"):
        assert not np.any(getattr(cb.batch.state, name).numpy()), name


@pytest.mark.parametrize(
    "extra",
    [
        {"loading": "oedometric"},
        {"loading": "shear"},
        {"loading": "biaxial", "rolling_friction": 0.2, "relaxation_time": 0.01, "stiffness_exponent": 1.4},
    ],
    ids=["oedometric", "shear", "biaxial_extensions"],
)
def test_periodic_cell_pairs_once_is_bit_identical(monkeypatch, extra):
    """The cell's kernel (kernels.periodic) on the same rule: stress, force and torque sums in row order."""
    sc = scenarios.get("periodic")
    params = sc.validate(
        {"particles": 100, "friction": 0.5, "max_strain": 0.01, "strain_increment": 0.002, "modulus": 5e3, **extra}
    )
    out = []
    for once in (True, False):
        monkeypatch.setattr(kc, "PAIRS_ONCE_ON_CPU", once)
        res = sc.run([Case("a", params, 1), Case("b", params, 2)], device="cpu")
        assert all(r.status == "done" for r in res), [r.error for r in res]
        keep = [{k: v for k, v in r.metrics.items() if "time" not in k} for r in res]
        out.append(json.dumps([keep, [r.series for r in res]], sort_keys=True, default=str))
    assert out[0] == out[1]
