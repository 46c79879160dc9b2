"""Scenario ``repose``: a column of particles released onto a floor (SPEC §7, seed fig 12).

The column is made like a compression specimen (grow, settle under gravity without
friction) between two temporary walls; then the walls go, the contact law of the test
(friction, cohesion) is switched on and the column collapses into a heap. When the
heap is still, its free surface is fitted with a line on each side: the repose angle.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import warp as wp

from ..genesis import check_fill, implied_particles, jittered_positions, particle_count, random_radii
from ..kernels.genesis import GenesisConfig, genesis_config, genesis_phase, start_test_law
from ..kernels.views import MaterialArrays, ParticleArrays, PhaseArrays, WallArrays, scenario_views
from ..model import WorldSpec
from ..params import Param, cohesion_from, cohesion_params, material_from, material_params
from ..structs import global_walls, struct_array
from .base import Case, Scenario, require
from .common import run_batch, time_steps, with_overrides

wp.set_module_options({"enable_backward": False})  # no gradients are taken: skip compiling the adjoint kernels

GROW, SETTLE, COLLAPSE = 0, 1, 2
GENESIS_DAMPING = 0.7

PARAMS = (
    with_overrides(material_params(), friction=0.5, wall_friction=0.5)
    + cohesion_params()
    + (
        Param("radius", 0.2e-3, "m", "mean particle radius", float, low=0.0, low_open=True),
        Param("radius_spread", 0.2, "-", "radii uniform in [r(1-s), r(1+s)]", float, low=0.0, high=0.9),
        Param("porosity", 0.35, "-", "target porosity for the particle count", float, low=0.05, high=0.9),
        Param(
            "particles", 0, "-", "number of particles; 0 = from the column size and porosity", int, low=0, high=200000
        ),
        Param("column_width", 4e-3, "m", "width of the released column", float, low=0.0, low_open=True),
        Param("column_height", 8e-3, "m", "height of the box the column is made in", float, low=0.0, low_open=True),
        Param(
            "floor_width",
            40e-3,
            "m",
            "length of the floor (particles beyond its ends are lost)",
            float,
            low=0.0,
            low_open=True,
        ),
        Param(
            "still_speed",
            1e-3,
            "-",
            "the heap is still when the mean speed is below this × sqrt(g r)",
            float,
            low=0.0,
            low_open=True,
        ),
        Param("max_time", 3.0, "s", "longest collapse time simulated", float, low=0.0, low_open=True),
    )
)


@wp.struct
class ReposeConfig:
    """Model: one repose world's column release, fixed for the run (SI units; steps are counts)."""

    genesis: GenesisConfig
    left_wall: int  # the column's walls' indices (global in the batch), removed at the release
    right_wall: int
    min_collapse_steps: int  # the heap collapses at least this many steps (5 fall times)
    max_collapse_steps: int  # and at most this many (max_time)
    still_speed: float  # mean particle speed below which the heap is still [m/s]


@wp.struct
class ReposeProgress:
    """State: one repose world's phase and the heap's motion."""

    phase: int  # GROW, SETTLE, COLLAPSE
    phase_step: int  # steps in the phase so far
    mean_speed: float  # mean particle speed at the last check [m/s]


@wp.kernel
def update_repose_worlds(
    parts: ParticleArrays,
    mat: MaterialArrays,
    ctl: PhaseArrays,
    walls: WallArrays,
    cfg: wp.array(dtype=ReposeConfig),
    # outputs
    world_status: wp.array(dtype=int),
    progress: wp.array(dtype=ReposeProgress),
):
    w = wp.tid()
    if world_status[w] != 0:
        return
    c = cfg[w]
    st = progress[w]  # a copy: written back at the end
    phase = st.phase
    ps = st.phase_step + 1
    st.phase_step = ps
    start = parts.start[w]
    count = parts.count[w]
    if phase < 2:
        gen = genesis_phase(w, phase, ps, c.genesis, parts, mat, ctl)
        if phase == 0 and gen[0] > 0.0:
            st.phase = 1
            st.phase_step = 0
        if phase == 1 and gen[0] > 0.0:
            # release: the column walls go, the test's contact law comes on
            walls.active[c.left_wall] = 0
            walls.active[c.right_wall] = 0
            start_test_law(w, c.genesis, mat, ctl)
            st.phase = 2
            st.phase_step = 0
    else:
        if ps % c.genesis.check_every == 0:
            speed = float(0.0)
            n = int(0)
            for k in range(count):
                i = start + k
                if parts.active[i] != 0:
                    speed += wp.length(parts.v[i])
                    n += 1
            speed = speed / float(wp.max(n, 1))
            st.mean_speed = speed
            if (ps >= c.min_collapse_steps and speed < c.still_speed) or ps >= c.max_collapse_steps:
                world_status[w] = 1
    progress[w] = st


class _World:
    """Host-side description of one repose world.

    ``cfg``: its ReposeConfig as field name → value (float64 host values, wall indices the
    world's own), for the device (struct_array) and for the metrics.
    """

    def __init__(self, spec, cfg, params, case):
        self.spec, self.cfg, self.params, self.case = spec, cfg, params, case


def _build(case: Case) -> _World:
    p = case.params
    mat = material_from(p)
    coh = cohesion_from(p, p["porosity"])
    rng = np.random.default_rng(case.seed)
    Wc, Hc, F = p["column_width"], p["column_height"], p["floor_width"]
    r, s = p["radius"], p["radius_spread"]
    n = p["particles"] or particle_count(Wc * Hc, p["porosity"], r, s)
    radii = random_radii(rng, n, r, s)
    x, s0 = jittered_positions(rng, radii, (-0.5 * Wc, 0.0), (0.5 * Wc, Hc))
    dt_gen, dt = time_steps(p["timestep_factor"], mat, float(radii.min()), float(radii.max()))
    walls = np.array(
        [[-0.5 * F, 0.0, 0.5 * F, 0.0], [-0.5 * Wc, 0.0, -0.5 * Wc, 1.5 * Hc], [0.5 * Wc, 0.0, 0.5 * Wc, 1.5 * Hc]]
    )
    lo, hi = (-0.5 * F - 4 * r, -2.0 * Hc), (0.5 * F + 4 * r, 1.6 * Hc)
    g = max(mat.gravity, 1e-12)
    fall = math.sqrt(2.0 * Hc / g)
    grow, relax, check = 2000, 1000, 100
    min_settle = int(fall / dt_gen)
    max_settle = max(20 * min_settle, 20000)
    min_collapse = int(5 * fall / dt)
    max_collapse = int(p["max_time"] / dt)
    still = p["still_speed"] * math.sqrt(g * r)
    cfg = {
        "genesis": genesis_config(grow, relax, check, min_settle, max_settle, s0, 1e-3, GENESIS_DAMPING, dt, coh),
        "left_wall": 1,
        "right_wall": 2,
        "min_collapse_steps": min_collapse,
        "max_collapse_steps": max_collapse,
        "still_speed": still,
    }
    spec = WorldSpec(
        mat, x, radii, lo=lo, hi=hi, dt=dt_gen, walls=walls, radius_scale=s0, escape_remove=True, cohesion=coh
    )
    spec.max_steps = 3000 + max_settle + max_collapse + 2 * check
    return _World(spec, cfg, p, case)


def bond_number(p: dict) -> float:
    """Granular Bond number Bo = F_vdw(z0)/(m g) of two discs of the mean radius (SPEC §4) [-].

    F_vdw(z0) = A R_eq/(6 z0²), R_eq = r/2, is the largest van der Waals pull of the pair
    under either law (under `cutoff` also the pull in every contact); m is the mass of one
    disc (``mass_model``, ``thickness``). Bo of order 1 or more: cohesion rivals weight.
    0 with vdW off; infinite without gravity.
    """
    if not p["vdw"]:
        return 0.0
    r = p["radius"]
    force = p["hamaker"] * (0.5 * r) / (6.0 * p["z0"] ** 2)
    if p["mass_model"] == "sphere":
        m = p["density"] * 4.0 / 3.0 * math.pi * r**3
    else:
        m = p["density"] * math.pi * r * r * p["thickness"]
    weight = m * p["gravity"]
    return force / weight if weight > 0 else math.inf


def free_surface_angle(x: np.ndarray, y: np.ndarray, r: np.ndarray, bin_width: float) -> dict:
    """Repose angle [deg] from a line fitted to each flank of the heap's free surface.

    The surface is the highest particle top (y + r) in each bin of width ``bin_width``;
    each flank is fitted between 15 % and 85 % of the heap height, where the slope is
    neither the rounded crest nor the thin toe.
    """
    top = y + r
    edges = np.arange(x.min() - bin_width, x.max() + 2 * bin_width, bin_width)
    idx = np.digitize(x, edges)
    xs, hs = [], []
    for b in np.unique(idx):
        sel = idx == b
        k = np.argmax(top[sel])
        xs.append(x[sel][k])
        hs.append(top[sel][k])
    xs, hs = np.array(xs), np.array(hs)
    H = hs.max()
    crest = xs[np.argmax(hs)]
    angles = []
    for side in (-1, 1):
        sel = (np.sign(xs - crest) == side) & (hs > 0.15 * H) & (hs < 0.85 * H)
        if np.count_nonzero(sel) >= 3:
            slope = np.polyfit(xs[sel], hs[sel], 1)[0]
            angles.append(math.degrees(math.atan(abs(slope))))
    angle = float(np.mean(angles)) if angles else float("nan")
    return {
        "repose_angle_deg": angle,
        "repose_angle_left_deg": angles[0] if angles else float("nan"),
        "heap_height_m": float(H),
        "surface_x_m": xs.tolist(),
        "surface_h_m": hs.tolist(),
    }


class ReposeBatch:
    def __init__(self, worlds: list[_World], device: str):
        from ..model import Batch
        from ..solver import Simulator

        self.worlds, self.device = worlds, device
        self.batch = batch = Batch([w.spec for w in worlds], device=device)
        W = len(worlds)
        # per-world configuration, wall indices made global in the batch
        cfg = global_walls([w.cfg for w in worlds], batch.model.np_world_wall_start, ("left_wall", "right_wall"))
        self.config = struct_array(ReposeConfig, cfg, device)
        self.progress = wp.zeros(W, dtype=ReposeProgress, device=device)  # per-world progress
        self.views = scenario_views(batch)  # the update kernel's Model/State/Control arrays
        self.sim = Simulator(batch, self.update)
        self.max_steps = max(w.spec.max_steps for w in worlds)

    def update(self, sim) -> None:
        b = sim.b
        wp.launch(
            update_repose_worlds,
            b.world_count,
            inputs=[
                *self.views,
                self.config,
            ],
            outputs=[
                b.state.world_status,
                self.progress,
            ],
            device=self.device,
        )

    def run(self, progress=None) -> float:
        W = len(self.worlds)

        def report(status):
            if progress is not None:
                ph = self.progress.numpy()["phase"]
                frac = np.where(status != 0, 1.0, 0.3 * ph)
                progress(float(frac.mean()), f"repose: {int(np.count_nonzero(status))}/{W} heaps still")

        return self.sim.run(self.max_steps, chunk=200 if self.device == "cpu" else 1000, progress=report)

    def collect(self, wall: float) -> list[dict]:
        b = self.batch
        status = b.state.world_status.numpy()
        reasons = self.sim.failure_reasons()
        x = b.state.particle_x.numpy().astype(float)
        r = b.state.particle_radius.numpy().astype(float)
        act = b.state.particle_active.numpy()
        fsum = b.state.particle_fsum.numpy().astype(float)
        steps = b.state.world_step.numpy()
        speed = self.progress.numpy()["mean_speed"]
        outs = []
        for k, w in enumerate(self.worlds):
            s0, n = int(b.model.np_world_particle_start[k]), int(b.model.np_world_particle_count[k])
            if status[k] != 1:
                outs.append({"status": "failed", "error": reasons[k], "metrics": {"steps": int(steps[k])}})
                continue
            sl = slice(s0, s0 + n)
            on = (act[sl] != 0) & (x[sl, 1] > -r[sl])
            xs, ys, rs = x[sl, 0][on], x[sl, 1][on], r[sl][on]
            m = free_surface_angle(xs, ys, rs, 2.0 * w.params["radius"])
            still = speed[k] < w.cfg["still_speed"]
            metrics = {
                "repose_angle_deg": m["repose_angle_deg"],
                "heap_height_m": m["heap_height_m"],
                "runout_m": float(np.max(np.abs(xs) + rs)) if len(xs) else float("nan"),
                "column_aspect_ratio": w.params["column_height"] / w.params["column_width"],
                "bond_number": bond_number(w.params),
                "particle_count": n,
                "particles_lost": int(n - np.count_nonzero(on)),
                "still": bool(still),
                "final_mean_speed_m_per_s": float(speed[k]),
                "dt_s": float(w.cfg["genesis"]["dt_test"]),
                "genesis_dt_s": float(w.spec.dt),
                "steps": int(steps[k]),
                "particle_steps": int(steps[k]) * n,
                "wall_time_s": wall,
            }
            series = {
                "surface": {"x_m": m["surface_x_m"], "height_m": m["surface_h_m"]},
                "particles": {
                    "x_m": xs.tolist(),
                    "y_m": ys.tolist(),
                    "r_m": rs.tolist(),
                    "contact_force_N": fsum[sl][on].tolist(),
                },
            }
            outs.append({"status": "done", "metrics": metrics, "series": series})
        return outs


def _simulate(worlds, device, progress):
    rb = ReposeBatch(worlds, device)
    wall = rb.run(progress)
    return rb.collect(wall)


class ReposeScenario(Scenario):
    name = "repose"
    description = "Angle of repose (seed §2.7, fig 12): a column released onto a floor; the heap's slope angle."
    params = PARAMS
    series_columns = {"surface": ("x_m", "height_m")}

    def check(self, p):
        require(
            p["radius"] * (1 + p["radius_spread"]) * 4 < p["column_width"],
            "radius",
            "a column must be at least 4 diameters wide",
        )
        require(p["floor_width"] > p["column_width"], "floor_width", "must be wider than the column")
        check_fill(
            p,
            p["column_width"] * p["column_height"],
            f"{p['column_width']:g} m × {p['column_height']:g} m column (column_width × column_height)",
        )

    def implied_particles(self, p):
        return implied_particles(p, p["column_width"] * p["column_height"])

    def build(self, case):
        return _build(case)

    def run(self, cases, device="cpu", progress=None):
        return run_batch(cases, _build, _simulate, device, progress)

    def write_report(self, results, out: Path, swept: list[str]) -> None:
        """A picture of each heap, coloured by contact force, with its fitted angle."""
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        from matplotlib.collections import PatchCollection
        from matplotlib.patches import Circle

        done = [r for r in results if r.status == "done"]
        if not done:
            return
        fig, axes = plt.subplots(len(done), 1, figsize=(8, 2.2 * len(done)), squeeze=False)
        for ax, r in zip(axes[:, 0], done):
            p = r.series["particles"]
            circles = [Circle((x * 1e3, y * 1e3), rr * 1e3) for x, y, rr in zip(p["x_m"], p["y_m"], p["r_m"])]
            col = PatchCollection(circles, cmap="inferno", linewidths=0)
            col.set_array(np.array(p["contact_force_N"]))
            ax.add_collection(col)
            ax.plot(
                np.array(r.series["surface"]["x_m"]) * 1e3,
                np.array(r.series["surface"]["height_m"]) * 1e3,
                "c-",
                lw=0.8,
            )
            ax.set_aspect("equal")
            ax.autoscale_view()
            label = ", ".join(f"{n}={r.params[n]}" for n in swept) or f"case {r.id}"
            title = f"{label}: repose angle {r.metrics['repose_angle_deg']:.1f}°"
            if r.params["vdw"]:
                # under the seed law resting contacts overlap, where it gives no attraction: no
                # cohesive clump at any z0, whatever the Bond number (SPEC §4, erratum 12)
                note = (
                    "no vdW in overlap, no clump at any z0" if r.params["vdw_law"] == "seed" else "vdW held in contact"
                )
                title += f", Bo = {r.metrics['bond_number']:.3g} ({r.params['vdw_law']} law: {note})"
            ax.set_title(title, fontsize=9)
            ax.set_xlabel("x [mm]")
            ax.set_ylabel("y [mm]")
            fig.colorbar(col, ax=ax, label="contact force sum [N]")
        fig.tight_layout()
        fig.savefig(out / "heaps.png", dpi=120)
        plt.close(fig)
