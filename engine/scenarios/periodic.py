"""Scenario ``periodic``: element tests in a periodic cell (no walls), strain-controlled.

A representative volume of a few hundred discs with periodic boundaries in both directions
(engine/kernels/periodic.py; YADE's periodic ``Cell``, LAMMPS ``fix deform``). Genesis,
without gravity: random discs grown frictionless in the cell, then an isotropic servo of
the cell to ``confining_stress`` (as YADE's PeriIsoCompressor); then the test's friction and
model extensions are switched on and the cell re-balanced at that stress. The test deforms
the cell affinely at ``strain_rate``: ``oedometric`` (ε_yy, L_x fixed), ``biaxial`` (ε_yy,
σ_xx servoed to the confining stress) or ``shear`` (simple shear, σ_yy servoed). Stress from
every contact, σ = (1/(A t)) Σ f ⊗ l, compression positive, sampled at fixed strain
increments. Platen friction needs the walled test (scenario ``compression``).
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import warp as wp

from ..contact import DASHPOT_CODES, LAW_CODES, MASS_CODES
from ..genesis import jittered_positions, mean_disc_area, packing_text, random_radii
from ..kernels import contact as kc
from ..kernels import periodic as kp
from ..large_strain import CONTACT_LAW_CODES
from ..model import FAIL_REASONS
from ..params import Param, ParamError, material_from, material_params
from .base import Case, Scenario, require
from .common import run_batch, time_steps
from .compression import curve_metrics, is_quasi_static, partial_curve_metrics

wp.set_module_options({"enable_backward": False})  # no gradients are taken: skip compiling the adjoint kernels

LOADINGS = {"oedometric": 0, "biaxial": 1, "shear": 2}
GENESIS_POROSITY = 0.4  # the cell's porosity when the discs reach full size: a gas, well below jamming
GROW_STEPS = 2000
GENESIS_DAMPING = 0.7  # strong local damping while the packing is made: only its end state matters
SERVO_STEPS = 20  # the servo's time constant is at least this many steps
SERVO_DASHPOT_TIMES = 4  # and at least this many dashpot times η/k_n (the affine stress's viscous part)
SERVO_STRAIN_PER_STEP = 1e-4  # the servo's largest strain a genesis step
MIN_PHASE_STEPS = 500
MAX_PHASE_STEPS = 40000
ROW_CAPACITY = int(kp.ROW_CAPACITY)
GRAPH_STEPS = 1000

UNUSED = {
    "wall_friction": "unused here: the cell has no walls (kept so that a diagnosis's fixed parameters apply to either scenario)",
    "gravity": "unused here: the cell has no gravity (kept so that a diagnosis's fixed parameters apply to either scenario)",
}

PARAMS = tuple(replace(p, doc=UNUSED[p.name]) if p.name in UNUSED else p for p in material_params()) + (
    Param("radius", 0.2e-3, "m", "mean particle radius", float, low=0.0, low_open=True),
    Param("radius_spread", 0.2, "-", "radii uniform in [r(1-s), r(1+s)]", float, low=0.0, high=0.9),
    Param(
        "particles",
        400,
        "-",
        "discs in the cell; at most 4000: a neighbour rebuild scans every pair of the cell (14 % of the run's time at 1024 discs, docs/periodic-cell.md)",
        int,
        low=16,
        high=4000,
    ),
    Param("aspect", 1.0, "-", "cell height over width L_y/L_x at genesis", float, low=0.25, high=4.0),
    Param(
        "confining_stress",
        50.0,
        "Pa",
        "isotropic stress the packing is made at; the lateral servo's target in biaxial, the normal one in shear",
        float,
        low=0.0,
        low_open=True,
    ),
    Param(
        "loading",
        "biaxial",
        "-",
        "oedometric: ε_yy at strain_rate with L_x fixed; biaxial: ε_yy at strain_rate with σ_xx servoed to confining_stress; shear: simple shear (tilt of the cell) at strain_rate with σ_yy servoed to confining_stress. The curve is axial strain against axial stress σ_yy (compression positive), or shear strain against shear stress in shear",
        str,
        choices=tuple(LOADINGS),
    ),
    Param("strain_rate", 0.01, "1/s", "axial (or shear) strain rate of the cell", float, low=0.0, low_open=True),
    Param(
        "max_inertial_number",
        0.0,
        "-",
        "if > 0, raise the strain rate up to the value whose inertial number I = ε̇ d sqrt(ρ/p) at the confining stress equals this (quasi-static below 1e-3); physical relaxation times shrink by the same factor; reported as strain_rate_speedup",
        float,
        low=0.0,
        high=1e-3,
    ),
    Param("max_strain", 0.1, "-", "strain at which the test stops", float, low=0.0, high=0.5, low_open=True),
    Param("strain_increment", 1e-3, "-", "strain between curve samples", float, low=1e-5, high=0.1),
    Param(
        "servo_tolerance",
        0.01,
        "-",
        "relative stress error of the isotropic servo that ends genesis and the re-balance",
        float,
        low=1e-5,
        high=0.5,
    ),
    Param(
        "packing",
        "",
        "-",
        "CSV of a cell made earlier (make_cell_packings: columns x, y, r [m] and the cell cell_lx, cell_ly, cell_xy [m] on every row) to start from instead of genesis (empty: generate); re-balanced at the confining stress with this run's contact law, friction and extensions, as a generated cell is after its frictionless genesis",
        str,
    ),
    Param(
        "settle_tolerance",
        0.01,
        "-",
        "unbalanced force (mean resultant / mean contact force) that ends genesis and the re-balance",
        float,
        low=1e-6,
        high=1.0,
    ),
)


@dataclass
class Layout:
    """Particles placed by hand instead of genesis: the test starts on them as they are."""

    s: np.ndarray
    """Reduced coordinates in [0, 1)², shape (n, 2) [-]."""
    radii: np.ndarray
    """Radii [m], shape (n,)."""
    cell: tuple[float, float, float]
    """Cell (L_x, L_y, tilt xy) [m]: h = [[L_x, xy], [0, L_y]]."""
    rebalance: bool = False
    """Re-balance at the confining stress with the test's law first (a packing), or test as placed."""


CELL_COLUMNS = ("x", "y", "r", "cell_lx", "cell_ly", "cell_xy")


def parse_cell_packing(text: str, field: str = "packing") -> Layout:
    """A cell packing from CSV text (:data:`CELL_COLUMNS`, metres); errors name the row, never quote it."""
    rows = [r for r in csv.reader(io.StringIO(text)) if r]
    head = [c.strip().lower() for c in rows[0]] if rows else []
    missing = [c for c in CELL_COLUMNS if c not in head]
    if missing:
        raise ParamError(
            field, f"missing column(s) {', '.join(missing)}; a cell packing has {','.join(CELL_COLUMNS)} [m]"
        )
    col = [head.index(c) for c in CELL_COLUMNS]
    try:
        data = np.array([[float(r[k]) for k in col] for r in rows[1:]], float).reshape(-1, 6)
    except (ValueError, IndexError):
        raise ParamError(field, "every row needs numbers in " + ", ".join(CELL_COLUMNS)) from None
    if len(data) == 0 or not np.all(np.isfinite(data)) or np.any(data[:, 2] <= 0) or np.any(data[0, 3:5] <= 0):
        raise ParamError(field, "no particles, a non-finite value, a radius <= 0 or a cell side <= 0")
    lx, ly, xy = (float(v) for v in data[0, 3:])
    h = np.array([[lx, xy], [0.0, ly]])
    s = np.linalg.solve(h, data[:, :2].T).T
    return Layout(s - np.floor(s), data[:, 2].copy(), (lx, ly, xy), rebalance=True)


def write_cell_packing(path, layout: Layout) -> None:
    """``layout`` as the CSV that ``packing`` reads back (positions x = h·s [m])."""
    lx, ly, xy = layout.cell
    x = np.asarray(layout.s, float) @ np.array([[lx, 0.0], [xy, ly]])
    n = len(layout.radii)
    rows = np.column_stack([x, layout.radii, np.full(n, lx), np.full(n, ly), np.full(n, xy)])
    np.savetxt(path, rows, delimiter=",", header=",".join(CELL_COLUMNS), comments="", fmt="%.17g")


class PeriodicWorld:
    """Host-side description of one periodic world: genesis from the case's seed, or a ``layout``."""

    def __init__(self, case: Case, layout: Layout | None = None):
        p = case.params
        self.case, self.params = case, p
        self.mat = mat = material_from(p)
        if layout is None and p["packing"]:
            text = case.inputs.get("packing")  # the content, from a service; else a local file's path
            layout = parse_cell_packing(packing_text(p["packing"]) if text is None else text)
        self.layout = layout
        if layout is not None:
            self.radii = radii = np.asarray(layout.radii, float)
            self.s = np.asarray(layout.s, float)
            self.cell = tuple(layout.cell)
            self.s0 = 1.0
        else:
            rng = np.random.default_rng(case.seed)
            n = p["particles"]
            self.radii = radii = random_radii(rng, n, p["radius"], p["radius_spread"])
            area = n * mean_disc_area(p["radius"], p["radius_spread"]) / (1.0 - GENESIS_POROSITY)
            lx = math.sqrt(area / p["aspect"])
            ly = area / lx
            x, s0 = jittered_positions(rng, radii, (0.0, 0.0), (lx, ly))
            self.s = x / np.array([lx, ly])
            self.cell = (lx, ly, 0.0)
            self.s0 = s0
        if min(self.cell[0], self.cell[1]) < 5 * 2 * radii.max():
            raise ValueError(
                f"particles: a cell of {len(radii)} discs is {self.cell[0]:.3g} m × {self.cell[1]:.3g} m, under 5 diameters across: a disc's image would come within reach of its neighbours' rows"
            )
        rmin, rmax = float(radii.min()), float(radii.max())
        self.dt_gen, self.dt = time_steps(p["timestep_factor"], mat, rmin, rmax)
        d = 2.0 * float(radii.mean())
        rate = p["strain_rate"]
        if p["max_inertial_number"] > 0:
            rate = max(rate, p["max_inertial_number"] / (d * math.sqrt(mat.density / p["confining_stress"])))
        self.rate = rate
        self.samples = int(math.floor(p["max_strain"] / p["strain_increment"] + 1e-9)) + 1
        load_steps = int(p["max_strain"] / (rate * self.dt))
        self.max_steps = GROW_STEPS + 2 * MAX_PHASE_STEPS + int(1.3 * load_steps) + 1000
        self.skin = 0.4 * float(radii.mean())
        # η/k_n = 2β sqrt(m_c/k_n) of two discs of the largest radius (the longest)
        m_max = particle_mass_host(mat, rmax)
        self.dashpot_time = 2.0 * mat.beta_n * math.sqrt(0.5 * m_max / (_affine_stiffness(mat, rmax) * mat.thickness))
        self.rmax = rmax

    @property
    def n(self) -> int:
        return len(self.radii)


def particle_mass_host(mat, r: float) -> float:
    """Disc ρπr²t or sphere 4/3·ρπr³ [kg], as gelsweep.engine.contact.particle_mass."""
    if mat.mass_model == "sphere":
        return mat.density * 4.0 / 3.0 * math.pi * r**3
    return mat.density * math.pi * r * r * mat.thickness


def _law(mat) -> kp.PeriodicLaw:
    m = kp.PeriodicLaw()
    m.law = LAW_CODES[mat.stiffness_law]
    m.modulus = mat.modulus
    m.thickness = mat.thickness
    m.density = mat.density
    m.mass_model = MASS_CODES[mat.mass_model]
    m.rotation = int(mat.rotation)
    m.kn_ks = mat.stiffness_ratio
    m.beta_n = mat.beta_n
    m.beta_s = mat.beta_s
    m.dashpot = DASHPOT_CODES[mat.dashpot]
    m.contact_law = CONTACT_LAW_CODES[mat.contact_law]
    m.poisson = mat.poisson_ratio
    m.friction = mat.friction
    m.local_damping = mat.local_damping
    m.exponent = mat.stiffness_exponent
    m.relaxation_time = mat.relaxation_time
    m.relax_ratio = mat.relaxing_ratio
    m.rolling_friction = mat.rolling_friction
    m.adhesion = mat.adhesion
    m.overlap_limit = mat.overlap_limit
    return m


def _affine_stiffness(mat, r: float) -> float:
    """k_n/t [Pa] of two discs of the mean radius: an upper bound of the packing's affine stiffness scale."""
    if LAW_CODES[mat.stiffness_law] == 1:
        kn = 2.0 * mat.modulus * 2.0 * r
    elif LAW_CODES[mat.stiffness_law] == 2:
        kn = mat.modulus * r
    else:
        kn = mat.modulus * mat.thickness
    return kn / mat.thickness


def _config(w: PeriodicWorld, first: int, genesis_only: bool = False) -> kp.PeriodicConfig:
    p = w.params
    c = kp.PeriodicConfig()
    c.genesis_only = int(genesis_only)
    c.loading = LOADINGS[p["loading"]]
    c.strain_rate = w.rate
    c.confining = p["confining_stress"]
    c.max_strain = p["max_strain"]
    c.d_strain = p["strain_increment"]
    c.samples = w.samples
    c.s0 = w.s0
    c.grow_steps = GROW_STEPS
    c.min_phase_steps = MIN_PHASE_STEPS
    c.max_phase_steps = MAX_PHASE_STEPS
    c.dt_test = w.dt
    c.tolerance = p["servo_tolerance"]
    c.unbalanced = p["settle_tolerance"]
    c.servo_time = max(SERVO_STEPS * w.dt_gen, SERVO_DASHPOT_TIMES * w.dashpot_time)
    c.servo_rate = SERVO_STRAIN_PER_STEP / w.dt_gen
    c.stiffness = _affine_stiffness(w.mat, float(w.radii.mean()))
    c.skin = w.skin
    c.reach = 2.0 * w.rmax
    c.first = first
    c.count = w.n
    c.max_steps = w.max_steps
    return c


def _control(w: PeriodicWorld) -> kp.CellControl:
    c = kp.CellControl()
    c.L = wp.mat22d(0.0, 0.0, 0.0, 0.0)
    genesis = w.layout is None
    c.mu = 0.0 if genesis else w.mat.friction  # made frictionless; the test's friction comes after genesis
    c.alpha = GENESIS_DAMPING if genesis else w.mat.local_damping
    c.dt = w.dt_gen if genesis else w.dt
    c.ext_on = 0 if genesis else 1
    c.radius_scale = w.s0
    c.time_scale = w.params["strain_rate"] / w.rate
    return c


def _progress(w: PeriodicWorld, h) -> kp.PeriodicProgress:
    pr = kp.PeriodicProgress()
    if w.layout is not None and w.layout.rebalance:
        pr.phase = kp.BALANCE  # a packing: re-balanced at the test's law, as a generated cell after genesis
    elif w.layout is not None:
        pr.phase = kp.LOAD  # a layout is tested as placed
        pr.h0 = h
    return pr


class PeriodicBatch:
    """The device side of a batch of periodic cells: arrays, one step's launches, collection."""

    def __init__(self, worlds: list[PeriodicWorld], device: str, genesis_only: bool = False):
        self.worlds, self.device = worlds, device
        W = len(worlds)
        counts = np.array([w.n for w in worlds], np.int32)
        starts = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int32)
        self.starts, self.counts = starts, counts
        self.N = N = int(counts.sum())
        K = ROW_CAPACITY

        def arr(a, dtype):
            return wp.array(a, dtype=dtype, device=device)

        r0 = np.concatenate([w.radii for w in worlds]).astype(np.float32)
        # Model
        self.particle_world = arr(np.repeat(np.arange(W, dtype=np.int32), counts), int)
        self.particle_radius0 = arr(r0, float)
        self.model = arr([_law(w.mat) for w in worlds], kp.PeriodicLaw)
        self.cfg = arr([_config(w, int(s), genesis_only) for w, s in zip(worlds, starts)], kp.PeriodicConfig)
        # State
        self.particle_s = arr(np.concatenate([w.s for w in worlds]).astype(np.float64), wp.vec2d)
        self.particle_u = wp.zeros(N, dtype=wp.vec2, device=device)
        self.particle_w = wp.zeros(N, dtype=float, device=device)
        self.particle_radius = arr(np.concatenate([w.radii * w.s0 for w in worlds]).astype(np.float32), float)
        self.particle_s_ref = wp.zeros(N, dtype=wp.vec2d, device=device)
        self.particle_r_ref = wp.zeros(N, dtype=float, device=device)
        self.nbr_count = wp.zeros(N, dtype=int, device=device)
        self.nbr_index = wp.zeros(N * K, dtype=int, device=device)
        self.nbr_shear = wp.zeros(N * K, dtype=float, device=device)
        self.nbr_aux = wp.zeros(N * K, dtype=wp.vec2, device=device)
        h = [wp.mat22d(w.cell[0], w.cell[2], 0.0, w.cell[1]) for w in worlds]
        self.cell_h = arr(h, wp.mat22d)
        self.cell_h_ref = arr(h, wp.mat22d)
        self.progress = arr([_progress(w, hw) for w, hw in zip(worlds, h)], kp.PeriodicProgress)
        self.world_status = wp.zeros(W, dtype=int, device=device)
        self.world_fail = wp.zeros(W, dtype=int, device=device)
        self.world_rebuild = arr(np.ones(W, np.int32), int)
        self.world_rebuild_next = wp.zeros(W, dtype=int, device=device)
        # per step results
        self.particle_f = wp.zeros(N, dtype=wp.vec2, device=device)
        self.particle_t = wp.zeros(N, dtype=float, device=device)
        self.particle_fsum = wp.zeros(N, dtype=float, device=device)
        self.particle_ncontact = wp.zeros(N, dtype=int, device=device)
        self.particle_stress = wp.zeros(N, dtype=wp.mat22, device=device)
        self.particle_overlap = wp.zeros(N, dtype=float, device=device)
        # a partner's share of the pairs computed by lower-index discs (the CPU's kernel); zero between launches
        self.pair_f = wp.zeros(N, dtype=wp.vec2, device=device)
        self.pair_t = wp.zeros(N, dtype=float, device=device)
        self.pair_fsum = wp.zeros(N, dtype=float, device=device)
        self.pair_n = wp.zeros(N, dtype=int, device=device)
        self.pair_stress = wp.zeros(N, dtype=wp.mat22, device=device)
        self.pair_overlap = wp.zeros(N, dtype=float, device=device)
        self.world_stress = wp.zeros(W, dtype=wp.mat22, device=device)
        self.S = S = max(w.samples for w in worlds)
        self.curve = wp.zeros(W * S, dtype=kp.CurveSample, device=device)
        # Control
        self.control = arr([_control(w) for w in worlds], kp.CellControl)
        extensions = any(
            w.mat.rolling_friction > 0
            or w.mat.relaxation_time > 0
            or w.mat.stiffness_exponent != 1.0
            or w.mat.adhesion > 0
            or w.mat.contact_law != "linear"
            for w in worlds
        )
        self.contact_kernel = periodic_contact_kernel(extensions, device)
        self.max_steps = max(w.max_steps for w in worlds)
        self.steps_taken = 0
        self._graphs: dict[int, object] = {}

    def step(self) -> None:
        d = self.device
        N, W = self.N, len(self.worlds)
        wp.launch(
            kp.rebuild_periodic_rows,
            N,
            inputs=[
                self.particle_world,
                self.particle_s,
                self.particle_radius,
                self.world_status,
                self.world_rebuild,
                self.cfg,
                self.cell_h,
            ],
            outputs=[
                self.nbr_count,
                self.nbr_index,
                self.nbr_shear,
                self.nbr_aux,
                self.particle_s_ref,
                self.particle_r_ref,
                self.cell_h_ref,
                self.world_fail,
            ],
            device=d,
        )
        wp.launch(
            self.contact_kernel,
            N,
            inputs=[
                self.particle_world,
                self.particle_s,
                self.particle_u,
                self.particle_w,
                self.particle_radius,
                self.particle_radius0,
                self.world_status,
                self.model,
                self.control,
                self.cell_h,
                self.nbr_count,
                self.nbr_index,
            ],
            outputs=[
                self.nbr_shear,
                self.nbr_aux,
                self.particle_f,
                self.particle_t,
                self.particle_fsum,
                self.particle_ncontact,
                self.particle_stress,
                self.particle_overlap,
                self.pair_f,
                self.pair_t,
                self.pair_fsum,
                self.pair_n,
                self.pair_stress,
                self.pair_overlap,
                self.world_fail,
            ],
            device=d,
        )
        wp.launch(
            kp.integrate_periodic,
            N,
            inputs=[
                self.particle_world,
                self.particle_radius0,
                self.particle_f,
                self.particle_t,
                self.world_status,
                self.model,
                self.control,
                self.cfg,
                self.cell_h,
                self.cell_h_ref,
                self.particle_s_ref,
                self.particle_r_ref,
            ],
            outputs=[
                self.particle_s,
                self.particle_u,
                self.particle_w,
                self.particle_radius,
                self.world_rebuild_next,
                self.world_fail,
            ],
            device=d,
        )
        wp.launch(
            kp.update_periodic_worlds,
            W,
            inputs=[
                self.cfg,
                self.model,
                self.particle_f,
                self.particle_fsum,
                self.particle_ncontact,
                self.particle_stress,
                self.particle_overlap,
                self.particle_radius,
                self.world_fail,
            ],
            outputs=[
                self.world_status,
                self.world_rebuild,
                self.world_rebuild_next,
                self.control,
                self.progress,
                self.cell_h,
                self.cell_h_ref,
                self.world_stress,
                self.curve,
            ],
            device=d,
        )

    def steps(self, n: int) -> None:
        """Advance ``n`` steps by replaying captured graphs (CUDA graphs; recorded launches on CPU)."""
        whole, rest = divmod(int(n), GRAPH_STEPS)
        for length in [GRAPH_STEPS] * whole + ([rest] if rest else []):
            g = self._graphs.get(length)
            if g is None:
                with wp.ScopedCapture(device=self.device) as cap:
                    for _ in range(length):
                        self.step()
                g = self._graphs[length] = cap.graph
            wp.capture_launch(g)
        self.steps_taken += int(n)

    def run(self, progress=None, until_phase: int | None = None) -> float:
        """Step until every world has stopped (or reached ``until_phase``); returns the wall time [s]."""
        import time

        t0 = time.perf_counter()
        chunk = 200 if self.device == "cpu" else 1000
        W = len(self.worlds)
        while self.steps_taken < self.max_steps:
            self.steps(min(chunk, self.max_steps - self.steps_taken))
            status = self.world_status.numpy()
            pr = self.progress.numpy()
            if progress is not None:
                frac = np.where(
                    status != 0,
                    1.0,
                    np.where(
                        pr["phase"] == kp.LOAD,
                        0.3 + 0.7 * pr["sample"] / np.maximum([w.samples for w in self.worlds], 1),
                        0.1 * pr["phase"],
                    ),
                )
                progress(float(frac.mean()), f"periodic: {int(np.count_nonzero(status))}/{W} worlds finished")
            if np.all(status != 0):
                break
            if until_phase is not None and np.all((pr["phase"] >= until_phase) | (status != 0)):
                break
        wp.synchronize_device(self.device)
        return time.perf_counter() - t0

    def failure_reasons(self) -> list[str | None]:
        status = self.world_status.numpy()
        fail = self.world_fail.numpy()
        return [
            FAIL_REASONS.get(int(f), f"failure code {int(f)}") if s == 2 or f else None for s, f in zip(status, fail)
        ]

    def collect(self, wall: float) -> list[dict]:
        status = self.world_status.numpy()
        reasons = self.failure_reasons()
        pr = self.progress.numpy()
        cv = self.curve.numpy().reshape(len(self.worlds), self.S)
        h = self.cell_h.numpy()
        outs = []
        for k, w in enumerate(self.worlds):
            p = w.params
            n_s = int(pr["sample"][k])
            c = cv[k, :n_s]
            shear = p["loading"] == "shear"
            strain = c["strain"].astype(float)
            stress = (-c["sxy"] if shear else c["syy"]).astype(float)
            steps = int(pr["step"][k])
            if status[k] != 1 and n_s == 0:
                outs.append({"status": "failed", "error": reasons[k], "metrics": {"steps": steps}})
                continue
            m = curve_metrics(strain, stress)
            if status[k] != 1:
                m.update(partial_curve_metrics(strain))
            mean = 0.5 * (c["sxx"] + c["syy"]).astype(float)
            pressure = np.maximum(mean, p["confining_stress"])
            d = 2.0 * float(w.radii.mean())
            inertial = w.rate * d * np.sqrt(p["density"] / pressure)
            h0 = pr["h0"][k]
            m.update(
                {
                    "porosity_reached": float(pr["porosity"][k]),
                    "coordination": float(pr["coordination"][k]),
                    "settle_unbalanced_ratio": float(pr["unbalanced"][k]),
                    "servo_stress_error": float(pr["stress_error"][k]),
                    "confining_stress_Pa": p["confining_stress"],
                    "cell_width_m": float(h0[0, 0]),
                    "cell_height_m": float(h0[1, 1]),
                    "particle_count": w.n,
                    "dt_s": w.dt,
                    "genesis_dt_s": w.dt_gen,
                    "steps": steps,
                    "particle_steps": steps * w.n,
                    "wall_time_s": wall,
                    "strain_rate_per_s": w.rate,
                    "strain_rate_speedup": w.rate / p["strain_rate"],
                    "inertial_number_max": float(inertial.max()) if len(inertial) else float("nan"),
                    "quasi_static": is_quasi_static(inertial),
                    "max_overlap": float(pr["overlap_max"][k]),
                    "final_cell_tilt_m": float(h[k][0, 1]),
                    "neighbour_rebuilds": int(pr["rebuilds"][k]),
                }
            )
            lateral = c["syy"] if shear else c["sxx"]
            series = {
                "stress_strain": {"strain": strain.tolist(), "stress_Pa": stress.tolist()},
                "cell": {
                    "strain": strain.tolist(),
                    "stress_xx_Pa": c["sxx"].astype(float).tolist(),
                    "stress_yy_Pa": c["syy"].astype(float).tolist(),
                    "stress_xy_Pa": c["sxy"].astype(float).tolist(),
                    "stress_yx_Pa": c["syx"].astype(float).tolist(),
                    "lateral_stress_Pa": lateral.astype(float).tolist(),
                    "volumetric_strain": c["volumetric"].astype(float).tolist(),
                    "time_s": c["time"].astype(float).tolist(),
                },
            }
            if status[k] == 1:
                outs.append({"status": "done", "metrics": m, "series": series})
            else:
                outs.append({"status": "failed", "error": reasons[k], "metrics": m, "series": series})
        return outs


_CONTACT_KERNELS: dict[tuple[bool, bool], wp.Kernel] = {}


def periodic_contact_kernel(extensions: bool, device, pairs_once: bool | None = None):
    """The cell's contact kernel for ``device``: pairs computed once on the CPU (see kernels.periodic)."""
    once = kc.pairs_once_on(device) if pairs_once is None else pairs_once
    key = (extensions, once)
    if key not in _CONTACT_KERNELS:
        _CONTACT_KERNELS[key] = kp.make_periodic_contacts(extensions, pairs_once=once)
    return _CONTACT_KERNELS[key]


def make_cell_packings(cases: list[Case], device: str, folder) -> list[str]:
    """Genesis only (growth, frictionless isotropic servo) of each case; each cell written as a ``packing`` CSV.

    Cases that start from the same cell then differ only in what they are tested with: the
    packing is made once, at one contact law, and no longer changes with a calibrated
    parameter (as a compression study's common packings). Each world stops the step its
    genesis ends, so a cell is the same whichever cases share the batch.
    """
    worlds = [PeriodicWorld(c) for c in cases]
    pb = PeriodicBatch(worlds, device, genesis_only=True)
    pb.run()
    status = pb.world_status.numpy()
    s = pb.particle_s.numpy()
    h = pb.cell_h.numpy()
    out = []
    for k, (c, w) in enumerate(zip(cases, worlds)):
        if status[k] != 1:
            raise RuntimeError(f"genesis of cell {c.id} failed: {pb.failure_reasons()[k]}")
        sel = slice(int(pb.starts[k]), int(pb.starts[k] + pb.counts[k]))
        lay = Layout(s[sel] - np.floor(s[sel]), w.radii, (float(h[k][0, 0]), float(h[k][1, 1]), float(h[k][0, 1])))
        path = Path(folder) / f"cell_{k}.csv"
        write_cell_packing(path, lay)
        out.append(str(path))
    return out


def _simulate(worlds: list[PeriodicWorld], device: str, progress):
    pb = PeriodicBatch(worlds, device)
    wall = pb.run(progress)
    return pb.collect(wall)


class PeriodicScenario(Scenario):
    name = "periodic"
    description = (
        "Element tests in a periodic cell without walls (oedometric, biaxial, simple shear): "
        "stress from every contact, strain-controlled affine deformation."
    )
    params = PARAMS
    series_columns = {
        "stress_strain": ("strain", "stress_Pa"),
        "cell": (
            "strain",
            "stress_xx_Pa",
            "stress_yy_Pa",
            "stress_xy_Pa",
            "stress_yx_Pa",
            "lateral_stress_Pa",
            "volumetric_strain",
            "time_s",
        ),
    }

    def check(self, p):
        require(p["strain_increment"] < p["max_strain"], "strain_increment", "must be smaller than max_strain")
        require(
            p["loading"] == "shear" or p["max_strain"] <= 0.3,
            "max_strain",
            "axial strain above 0.3 squeezes the cell below the minimum image's reach",
        )

    def check_packing(self, text):
        parse_cell_packing(text)

    def implied_particles(self, p):
        return int(p["particles"])

    def build(self, case):
        return PeriodicWorld(case)

    def run(self, cases, device="cpu", progress=None):
        return run_batch(cases, PeriodicWorld, _simulate, device, progress)


__all__ = ["PeriodicScenario", "PeriodicBatch", "PeriodicWorld", "Layout", "make_cell_packings", "parse_cell_packing"]
