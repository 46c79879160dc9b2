"""Specimen genesis on the host (SPEC §5): particle count, radii and start positions.

The device then grows the radii from a small start scale to full size without
friction or gravity, relaxes, settles under gravity and treats floaters (see
``scenarios/compression.py``). Start positions are a jittered lattice at the small
scale: random enough to forget the lattice once grown, and free of overlaps by
construction, so genesis costs O(N) host time for any batch size.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from .params import ParamError

__all__ = ["particle_count", "random_radii", "jittered_positions", "read_packing"]


def particle_count(area: float, porosity: float, r_mean: float, spread: float) -> int:
    """N = 4A(1-n)/(π <d²>) for diameters uniform in [2r(1-s), 2r(1+s)] (seed §3.2).

    <d²> = 4 r² (1 + s²/3) for the uniform distribution.
    """
    d2 = 4.0 * r_mean**2 * (1.0 + spread**2 / 3.0)
    return max(1, int(round(4.0 * area * (1.0 - porosity) / (math.pi * d2))))


def random_radii(rng: np.random.Generator, n: int, r_mean: float, spread: float) -> np.ndarray:
    """Radii [m] with diameters uniform in [2r(1-s), 2r(1+s)]."""
    return rng.uniform(r_mean * (1.0 - spread), r_mean * (1.0 + spread), n)


def jittered_positions(rng: np.random.Generator, radii: np.ndarray, lo, hi) -> tuple[np.ndarray, float]:
    """Centres in the box [lo, hi] [m] and the radius scale s0 at which none overlap.

    Sites of a lattice with at least n cells are drawn without replacement and
    jittered within their cells; discs of radius s0·r then fit inside their cells.
    """
    n = len(radii)
    w, h = hi[0] - lo[0], hi[1] - lo[1]
    nx = max(1, int(math.ceil(math.sqrt(n * w / h))))
    ny = max(1, int(math.ceil(n / nx)))
    while nx * ny < n:
        ny += 1
    ax, ay = w / nx, h / ny
    a = min(ax, ay)
    s0 = min(0.5, 0.45 * a / radii.max())
    # sites in lattice order: neighbours in space are neighbours in memory, so the
    # neighbour gathers of a warp touch few cache lines
    sites = np.sort(rng.choice(nx * ny, size=n, replace=False))
    ix, iy = sites % nx, sites // nx
    half_x = 0.5 * ax - s0 * radii
    half_y = 0.5 * ay - s0 * radii
    x = lo[0] + (ix + 0.5) * ax + rng.uniform(-1, 1, n) * half_x
    y = lo[1] + (iy + 0.5) * ay + rng.uniform(-1, 1, n) * half_y
    return np.stack([x, y], axis=1), s0


def read_packing(path: str, field: str = "packing") -> tuple[np.ndarray, np.ndarray]:
    """Read a packing CSV with columns x, y, r in metres (header ``x,y,r``, or with units ``x_m``…)."""
    p = Path(path)
    if not p.is_file():
        raise ParamError(field, f"no such file: {path}")
    with p.open(newline="") as f:
        rows = list(csv.reader(f))
    if not rows:
        raise ParamError(field, "empty file")
    head = [c.strip().lower() for c in rows[0]]
    names = {c.split("_")[0].split("[")[0].strip(): k for k, c in enumerate(head)}
    missing = [c for c in ("x", "y", "r") if c not in names]
    if missing:
        raise ParamError(field, f"missing column(s) {', '.join(missing)}; need x,y,r in metres")
    try:
        data = np.array([[float(r[names[c]]) for c in ("x", "y", "r")] for r in rows[1:] if r], dtype=float)
    except (ValueError, IndexError) as e:
        raise ParamError(field, f"bad number in packing: {e}") from None
    if len(data) == 0:
        raise ParamError(field, "no particles in packing")
    if not np.all(np.isfinite(data)):
        raise ParamError(field, "non-finite value in packing")
    if np.any(data[:, 2] <= 0):
        raise ParamError(field, "radius column r must be > 0 m")
    return data[:, :2].copy(), data[:, 2].copy()
