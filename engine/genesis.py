"""Specimen genesis on the host (SPEC §5): particle count, radii and start positions.

The device then grows the radii from a small start scale to full size without
friction or gravity, relaxes, settles under gravity and treats floaters (see
``scenarios/compression.py``). Start positions are a jittered lattice at the small
scale: random enough to forget the lattice once grown, and free of overlaps by
construction, so genesis costs O(N) host time for any batch size.
"""

from __future__ import annotations

import csv
import io
import math
import os
from pathlib import Path

import numpy as np

from .params import ParamError

__all__ = [
    "particle_count",
    "implied_particles",
    "check_fill",
    "memory_bytes",
    "random_radii",
    "jittered_positions",
    "read_packing",
    "parse_packing",
    "DENSEST_DISC_PACKING",
    "BYTES_PER_PARTICLE",
]

DENSEST_DISC_PACKING = math.pi / math.sqrt(12.0)
"""Area fraction of the hexagonal packing of equal discs [-], the densest there is. Genesis grows discs
of random sizes at random sites and never orders them so; a count that would cover more of its box
cannot be made without overlaps that the contacts fail on ("runaway overlap")."""

BYTES_PER_PARTICLE = 2048
"""Memory one particle of a batch takes [bytes], for budgets: the batch's arrays measured 1.06-1.08 KiB a
particle (a compression batch on the CPU of 1·10⁵ and 8·10⁵ particles, resident size after building it),
doubled for the run's temporaries and the results collected on the host."""


def particle_count(area: float, porosity: float, r_mean: float, spread: float) -> int:
    """N = 4A(1-n)/(π <d²>) for diameters uniform in [2r(1-s), 2r(1+s)] (seed §3.2).

    <d²> = 4 r² (1 + s²/3) for the uniform distribution.
    """
    d2 = 4.0 * r_mean**2 * (1.0 + spread**2 / 3.0)
    return max(1, int(round(4.0 * area * (1.0 - porosity) / (math.pi * d2))))


def mean_disc_area(r_mean: float, spread: float) -> float:
    """<πr²> [m²] for diameters uniform in [2r(1-s), 2r(1+s)]: πr²(1 + s²/3)."""
    return math.pi * r_mean**2 * (1.0 + spread**2 / 3.0)


def implied_particles(p: dict, area: float) -> int:
    """Particles genesis makes in a fill box of ``area`` [m²]: ``particles``, or 0 = from ``porosity``
    (``radius`` [m], ``radius_spread`` [-]), as the scenarios' world builders count them."""
    n = int(p.get("particles") or 0)
    return n or particle_count(area, p["porosity"], p["radius"], p["radius_spread"])


def check_fill(p: dict, area: float, box: str) -> int:
    """The implied particle count; ParamError naming the parameters if its discs cannot fit the box.

    ``box`` says which box, with the parameters that size it (``"20 mm × 10 mm box (width × height)"``).
    """
    n = implied_particles(p, area)
    cover = n * mean_disc_area(p["radius"], p["radius_spread"]) / area
    if cover > DENSEST_DISC_PACKING:
        field, given = (
            ("particles", f"{n} particles")
            if p.get("particles")
            else ("porosity", f"porosity {p['porosity']:g} ({n} particles)")
        )
        raise ParamError(
            field,
            f"{given} of radius {p['radius']:g} m (spread {p['radius_spread']:g}) would cover "
            f"{100 * cover:.0f} % of the {box}; discs cover at most {100 * DENSEST_DISC_PACKING:.1f} % "
            f"(hexagonal packing): give fewer particles, a smaller radius or a larger box",
        )
    return n


def memory_bytes(particles: int) -> int:
    """Estimated memory [bytes] of a batch of this many particles (all its worlds)."""
    return int(particles) * BYTES_PER_PARTICLE


def physical_memory() -> int | None:
    """This machine's memory [bytes], or None where the system does not say."""
    try:
        return int(os.sysconf("SC_PHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (AttributeError, OSError, ValueError):
        return None


def check_batch_memory(counts: list[int], params: dict, budget: int | None, what: str) -> None:
    """ParamError naming the parameters if cases of ``counts`` particles together need more than ``budget`` bytes.

    ``params`` are one case's (to name ``particles`` or ``radius``); ``what`` names the budget in the message.
    """
    need = memory_bytes(sum(counts))
    if budget is None or need <= budget:
        return
    field = "particles" if params.get("particles") else "radius"
    raise ParamError(
        field,
        f"{len(counts)} case(s) of up to {max(counts)} particles ({sum(counts)} in all) need about "
        f"{need / 2**30:.1f} GiB, more than {what} ({budget / 2**30:.1f} GiB): fewer seeds or "
        f"sweep values, fewer particles or a larger radius",
    )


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
    """Read a packing CSV file with columns x, y, r in metres (header ``x,y,r``, or with units ``x_m``…).

    For a local user's own file (``gelsweep run --set packing=FILE``); a service passes the
    content to :func:`parse_packing` instead and never names a path.
    """
    return parse_packing(packing_text(path, field), field)


def packing_text(path: str, field: str = "packing") -> str:
    """The text of a local packing file; :class:`ParamError` on ``field`` if there is none."""
    p = Path(path)
    if not p.is_file():
        raise ParamError(field, f"no such file: {path}")
    return p.read_text(errors="replace")


def parse_packing(text: str, field: str = "packing") -> tuple[np.ndarray, np.ndarray]:
    """Centres (N, 2) and radii (N,) [m] of a packing given as CSV text (columns x, y, r in metres).

    Errors name the row and column but never quote the content (it may be anything).
    """
    rows = list(csv.reader(io.StringIO(text)))
    if not rows:
        raise ParamError(field, "empty packing")
    head = [c.strip().lower() for c in rows[0]]
    names = {c.split("_")[0].split("[")[0].strip(): k for k, c in enumerate(head)}
    missing = [c for c in ("x", "y", "r") if c not in names]
    if missing:
        raise ParamError(field, f"missing column(s) {', '.join(missing)} in the header; need x,y,r in metres")
    data = []
    for i, row in enumerate(rows[1:], start=2):
        if not row:
            continue
        try:
            data.append([float(row[names[c]]) for c in ("x", "y", "r")])
        except (ValueError, IndexError):
            raise ParamError(field, f"row {i}: x, y and r must be numbers [m]") from None
    data = np.array(data, dtype=float).reshape(-1, 3)
    if len(data) == 0:
        raise ParamError(field, "no particles in packing")
    if not np.all(np.isfinite(data)):
        raise ParamError(field, "non-finite value in packing")
    if np.any(data[:, 2] <= 0):
        raise ParamError(field, "radius column r must be > 0 m")
    return data[:, :2].copy(), data[:, 2].copy()
