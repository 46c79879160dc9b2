"""Syringe geometry from wall segments (SPEC §8): barrel, converging nozzle, needle,
substrate, piston and a temporary outlet wall.

Coordinates [m]: the needle axis is x = 0 and the needle exit is y = 0, so the needle
occupies 0 <= y <= L, the nozzle cone L <= y <= L + h_c and the barrel lies above it.
The substrate is the line y = -standoff. Everything here is host-side numpy: the
device sees plain wall segments and region boxes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Syringe", "REGIONS", "WALL_NAMES"]

REGIONS = ("entry", "center", "exit", "substrate")
"""Contact-force monitoring regions, in the order of the device arrays."""

WALL_NAMES = (
    "substrate",
    "outlet",
    "needle_left",
    "needle_right",
    "cone_left",
    "cone_right",
    "barrel_left",
    "barrel_right",
    "piston",
)
"""Wall segments, in the order :meth:`Syringe.walls` returns them."""

REGION_DIAMETERS = 5.0
"""Height of a monitoring band in mean particle diameters [-] (less for short needles)."""


@dataclass(frozen=True)
class Syringe:
    """A 2D syringe; all lengths in metres, the cone half-angle in degrees."""

    nozzle_diameter: float
    """Needle inner diameter d [m]."""
    needle_length: float
    """Needle length L [m]."""
    barrel_width: float
    """Barrel inner width B [m]."""
    cone_angle: float
    """Half-angle between a nozzle wall and the needle axis [deg]; 90 would be a flat bottom."""
    fill_height: float
    """Height of the barrel box in which particles are generated [m]."""
    standoff: float
    """Gap between the needle exit and the substrate [m]."""
    substrate_width: float
    """Width of the substrate [m]; material that rolls off its ends is lost."""
    radius: float
    """Mean particle radius [m] (sets the monitoring bands and margins)."""
    radius_max: float
    """Largest particle radius [m]."""

    @classmethod
    def from_params(cls, p: dict) -> Syringe:
        """The syringe of a validated extrusion parameter dict (lengths in m, ``cone_angle`` in deg)."""
        return cls(
            nozzle_diameter=p["nozzle_diameter"],
            needle_length=p["needle_length"],
            barrel_width=p["barrel_width"],
            cone_angle=p["cone_angle"],
            fill_height=p["fill_height"],
            standoff=p["standoff"],
            substrate_width=p["substrate_width"],
            radius=p["radius"],
            radius_max=p["radius"] * (1.0 + p["radius_spread"]),
        )

    @property
    def cone_height(self) -> float:
        """h_c = (B - d)/2 / tan(θ) [m]."""
        return 0.5 * (self.barrel_width - self.nozzle_diameter) / math.tan(math.radians(self.cone_angle))

    @property
    def y_needle_top(self) -> float:
        """Nozzle → needle transition [m]."""
        return self.needle_length

    @property
    def y_barrel_bottom(self) -> float:
        """Barrel → nozzle transition [m]."""
        return self.needle_length + self.cone_height

    @property
    def y_fill_top(self) -> float:
        """Top of the generation box, where the piston starts during genesis [m]."""
        return self.y_barrel_bottom + self.fill_height

    @property
    def y_substrate(self) -> float:
        return -self.standoff

    @property
    def y_barrel_top(self) -> float:
        """Top of the barrel walls: a margin above the fill so that the piston's ends stay on them [m]."""
        return self.y_fill_top + 4.0 * self.radius_max

    @property
    def height(self) -> float:
        """Total height from the substrate to the barrel top [m]."""
        return self.y_barrel_top - self.y_substrate

    def fall_time(self, gravity: float) -> float:
        """Free-fall time through the syringe's height, sqrt(2H/g) [s] (infinite without gravity)."""
        return math.sqrt(2.0 * self.height / gravity) if gravity > 0 else math.inf

    def lo(self) -> tuple[float, float]:
        """Domain lower corner [m]: a particle below the substrate or beyond its ends has left."""
        m = 6.0 * self.radius_max
        half = 0.5 * max(self.barrel_width, self.substrate_width)
        return (-half - m, self.y_substrate - m)

    def hi(self) -> tuple[float, float]:
        m = 6.0 * self.radius_max
        half = 0.5 * max(self.barrel_width, self.substrate_width)
        return (half + m, self.y_barrel_top + m)

    def fill_box(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """Generation box ((x0, y0), (x1, y1)) [m] inside the barrel."""
        b = 0.5 * self.barrel_width
        return (-b, self.y_barrel_bottom), (b, self.y_fill_top)

    def walls(self) -> np.ndarray:
        """Segments (x0, y0, x1, y1) [m], in the order of :data:`WALL_NAMES`."""
        r, L, B = 0.5 * self.nozzle_diameter, self.needle_length, 0.5 * self.barrel_width
        yb, yt, ys = self.y_barrel_bottom, self.y_barrel_top, self.y_substrate
        S = 0.5 * self.substrate_width
        return np.array(
            [
                [-S, ys, S, ys],  # substrate
                [-r, 0.0, r, 0.0],  # outlet (closed during genesis)
                [-r, 0.0, -r, L],  # needle
                [r, 0.0, r, L],
                [-r, L, -B, yb],  # nozzle cone
                [r, L, B, yb],
                [-B, yb, -B, yt],  # barrel
                [B, yb, B, yt],
                [-B, self.y_fill_top, B, self.y_fill_top],  # piston
            ],
            dtype=float,
        )

    def wall_index(self, name: str) -> int:
        return WALL_NAMES.index(name)

    def half_width(self, y: np.ndarray) -> np.ndarray:
        """Inner half-width of the syringe at height y [m] (NaN below the needle exit)."""
        y = np.asarray(y, dtype=float)
        r, B, L, yb = 0.5 * self.nozzle_diameter, 0.5 * self.barrel_width, self.needle_length, self.y_barrel_bottom
        cone = r + (y - L) * (B - r) / max(yb - L, 1e-30)
        return np.where(y < 0.0, np.nan, np.where(y <= L, r, np.where(y <= yb, cone, B)))

    @property
    def band(self) -> float:
        """Monitoring band height h = min(L/3, 5 mean diameters) [m]."""
        return min(self.needle_length / 3.0, REGION_DIAMETERS * 2.0 * self.radius)

    def regions(self) -> np.ndarray:
        """Boxes (x0, y0, x1, y1) [m] of :data:`REGIONS`.

        entry: a band of height h centred on the nozzle → needle transition, as wide as
        the cone at its top; center: a band centred at mid-needle, the bore wide; exit: a
        band centred on the needle exit, the bore wide; substrate: the band of height
        min(h, standoff/2) on the substrate, the substrate wide.
        """
        h, L, r = self.band, self.needle_length, 0.5 * self.nozzle_diameter
        re = r + 0.5 * h * math.tan(math.radians(self.cone_angle))
        S = 0.5 * self.substrate_width
        hs = min(h, 0.5 * self.standoff)
        return np.array(
            [
                [-re, L - 0.5 * h, re, L + 0.5 * h],
                [-r, 0.5 * L - 0.5 * h, r, 0.5 * L + 0.5 * h],
                [-r, -0.5 * h, r, 0.5 * h],
                [-S, self.y_substrate, S, self.y_substrate + hs],
            ],
            dtype=float,
        )

    def interior_area(self, y_top: float) -> float:
        """Area inside the syringe from the needle exit to height y_top in the barrel [m²]."""
        d, B, L, hc = self.nozzle_diameter, self.barrel_width, self.needle_length, self.cone_height
        return d * L + 0.5 * (d + B) * hc + B * max(0.0, y_top - self.y_barrel_bottom)

    def field_box(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """Region of the contour field [m]: the barrel's width, substrate to fill top."""
        b = 0.5 * self.barrel_width
        return (-b, self.y_substrate), (b, self.y_fill_top)
