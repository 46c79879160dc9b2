"""Make examples/grain_size/measured.csv: "measured" moduli that do not depend on grain size.

SPEC erratum 10: the seed's stiffness law (eq 2.8, k_n = 2E_c(R_a+R_b)) makes the 2D
modulus grow with the grain radius, while the measured hydrogel's does not. This script
makes the "measurement" with the size-free `deformability` law at r = 0.1, 0.2 and 0.4 mm
(other packings than any diagnosis uses, 3 % noise); diagnosing it with the seed law as the
baseline names `stiffness_law` as the cause (see README.md next to this file).

    python examples/grain_size/make_measured.py [--device cuda]
"""

import argparse
from pathlib import Path

from gelsweep.engine.diagnosis.measured import write_measured_csv
from gelsweep.engine.diagnosis.synthetic import synthesize

FIXED = {"width": 8e-3, "height": 4e-3, "friction": 0.5, "wall_friction": 0.1}


def make(device: str = "cpu", fixed: dict = FIXED, max_strain: float = 0.1):
    """The three "measured" tests at r = 0.1, 0.2 and 0.4 mm (a MeasuredSet)."""
    tests = [{"id": f"r{r * 1e3:.1f}mm", "radius": r, "platen_speed": 4e-5} for r in (0.1e-3, 0.2e-3, 0.4e-3)]
    return synthesize(fixed, {"modulus": 5e3}, tests, max_strain=max_strain, seeds=(1000,), noise=0.03, device=device)


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default="cpu")
    args = ap.parse_args()
    out = write_measured_csv(make(args.device), Path(__file__).with_name("measured.csv"))
    print(f"wrote {out}")
