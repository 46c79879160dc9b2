"""One step = neighbours → contact forces (particles and walls) → integrate → scenario
update → time and walls. The host drives chunks of steps (one captured graph, replayed) and
looks at the per-world status between chunks only."""

from __future__ import annotations

import os
import time
from collections.abc import Callable

import numpy as np
import warp as wp

from .kernels import contact as kc
from .kernels import integrate as ki
from .kernels import neighbors as kn
from .kernels.bonds import launch_bonds
from .large_strain import CONTACT_LAW_CODES
from .model import FAIL_REASONS, TATARA_OVERLAP_REASON, Batch

wp.set_module_options({"enable_backward": False})  # no gradients are taken: skip compiling the adjoint kernels

__all__ = ["Simulator", "RUNNING", "DONE", "FAILED"]

RUNNING, DONE, FAILED = 0, 1, 2
GRAPH_STEPS = 1000  # steps per captured graph: longer calls replay it
FAIL_STEP_LIMIT = wp.constant(6)  # FAIL_REASONS[6]
WORLD_FAILED = wp.constant(FAILED)

if not os.environ.get("GELSWEEP_WARP_VERBOSE"):
    wp.config.quiet = True  # module-load chatter would drown the progress bar
    wp.config.log_level = wp.LOG_WARNING


@wp.func
def move_wall(
    k: int,
    t: wp.float64,
    wall_anchor0: wp.array(dtype=wp.vec2),
    wall_anchor1: wp.array(dtype=wp.vec2),
    wall_t0: wp.array(dtype=wp.float64),
    wall_v: wp.array(dtype=wp.vec2),
    wall_p0: wp.array(dtype=wp.vec2),
    wall_p1: wp.array(dtype=wp.vec2),
):
    """Wall ``k`` at world time ``t`` [s]: its anchor moved on at its velocity."""
    # positions from the anchor and elapsed time (float64), not by summing tiny
    # per-step increments in float32
    el = t - wall_t0[k]
    v = wall_v[k]
    d = wp.vec2(float(wp.float64(v[0]) * el), float(wp.float64(v[1]) * el))
    wall_p0[k] = wall_anchor0[k] + d
    wall_p1[k] = wall_anchor1[k] + d


@wp.kernel
def advance_world_time(
    world_status: wp.array(dtype=int),
    world_dt: wp.array(dtype=float),
    world_wall_start: wp.array(dtype=int),
    world_wall_count: wp.array(dtype=int),
    wall_anchor0: wp.array(dtype=wp.vec2),
    wall_anchor1: wp.array(dtype=wp.vec2),
    wall_t0: wp.array(dtype=wp.float64),
    wall_v: wp.array(dtype=wp.vec2),
    world_max_steps: wp.array(dtype=int),
    # outputs
    world_time: wp.array(dtype=wp.float64),
    world_step: wp.array(dtype=int),
    world_rebuild_next: wp.array(dtype=int),
    world_rebuild: wp.array(dtype=int),
    wall_p0: wp.array(dtype=wp.vec2),
    wall_p1: wp.array(dtype=wp.vec2),
    world_fail: wp.array(dtype=int),
):
    w = wp.tid()
    # the next step's rebuild flag, raised by this step's integrator (one launch fewer a step)
    world_rebuild[w] = world_rebuild_next[w]
    world_rebuild_next[w] = 0
    if world_status[w] != 0:
        return
    t = world_time[w] + wp.float64(world_dt[w])
    world_time[w] = t
    n = world_step[w] + 1
    world_step[w] = n
    # each world's own step limit, on the device: a case stops at the same step alone and in
    # a batch that runs longer for its other cases (batch invariance)
    if n >= world_max_steps[w]:
        world_fail[w] = FAIL_STEP_LIMIT
        world_status[w] = WORLD_FAILED  # read above, written here
    # the world's few walls move here, in its own thread, rather than in a launch of their own
    # (per-wall launches were a tenth of a large batch's step)
    k0 = world_wall_start[w]
    for k in range(k0, k0 + world_wall_count[w]):
        move_wall(k, t, wall_anchor0, wall_anchor1, wall_t0, wall_v, wall_p0, wall_p1)


@wp.kernel
def freeze_failed_worlds(
    world_fail: wp.array(dtype=int),
    # outputs
    world_status: wp.array(dtype=int),
):
    w = wp.tid()
    if world_fail[w] != 0 and world_status[w] == 0:
        world_status[w] = 2


@wp.func
def restart_wall_at_height(
    k: int,
    y: float,
    t: wp.float64,
    v: wp.vec2,
    wall_anchor0: wp.array(dtype=wp.vec2),
    wall_anchor1: wp.array(dtype=wp.vec2),
    wall_t0: wp.array(dtype=wp.float64),
    wall_v: wp.array(dtype=wp.vec2),
    wall_p0: wp.array(dtype=wp.vec2),
    wall_p1: wp.array(dtype=wp.vec2),
):
    """Put horizontal wall ``k`` (platen, piston) at height ``y`` [m] at time ``t`` and
    move it on at ``v`` [m/s] from there (move_wall measures from this anchor)."""
    a0 = wall_anchor0[k]
    a1 = wall_anchor1[k]
    wall_anchor0[k] = wp.vec2(a0[0], y)
    wall_anchor1[k] = wp.vec2(a1[0], y)
    wall_p0[k] = wp.vec2(a0[0], y)
    wall_p1[k] = wp.vec2(a1[0], y)
    wall_t0[k] = t
    wall_v[k] = v


class Simulator:
    """Advances a :class:`Batch`; ``world_update(sim)`` launches the scenario's per-world kernel."""

    def __init__(self, batch: Batch, world_update: Callable[[Simulator], None] | None = None):
        self.b = batch
        self.device = batch.device
        self._graphs: dict[int, wp.Graph] = {}
        self.world_update = world_update
        self.steps_taken = 0
        # compile in the model extensions and cohesion only where a world (or a wall's own friction) uses them
        extensions = batch.any_extension or (batch.wall_count > 0 and bool(np.any(batch.wall_mu.numpy() >= 0)))
        self.contact_kernel = kc.contact_kernel(extensions, batch.any_cohesion, self.device)

    def __setattr__(self, name, value):
        # a captured graph holds the kernels and callbacks it was recorded with: changing
        # one drops the graphs, so the next steps() records the new ones
        if name in ("contact_kernel", "world_update") and "_graphs" in self.__dict__:
            self._graphs.clear()
        super().__setattr__(name, value)

    # -- one step -----------------------------------------------------------------
    def step(self) -> None:
        b = self.b
        d = self.device
        N, W = b.particle_count, b.world_count
        K = b.row_capacity
        if N:
            grid = [b.world_grid_lo, b.world_grid_n, b.world_cell_size, b.world_cell_start]
            wp.launch(
                kn.bin_particles,
                max(N, b.wall_count),
                inputs=[
                    b.particle_world,
                    b.particle_active,
                    b.particle_x,
                    b.world_status,
                    b.world_rebuild,
                    *grid,
                    b.cell_capacity,
                    N,
                ],
                outputs=[b.cell_count, b.cell_items, b.world_fail, b.wall_f],
                device=d,
            )
            wp.launch(
                kn.build_neighbor_rows,
                N,
                inputs=[
                    b.particle_world,
                    b.particle_active,
                    b.particle_x,
                    b.particle_radius,
                    b.world_status,
                    b.world_rebuild,
                    *grid,
                    b.world_skin,
                    b.world_range,
                    b.cell_capacity,
                    b.cell_count,
                    b.cell_items,
                    K,
                    b.nbr_count,
                    b.nbr_index,
                    b.nbr_shear,
                    b.nbr_state,
                    b.nbr_aux,
                ],
                outputs=[b.tmp_count, b.tmp_index, b.tmp_shear, b.tmp_state, b.tmp_aux, b.world_fail],
                device=d,
            )
            wp.launch(
                kn.commit_neighbor_rows,
                N,
                inputs=[
                    b.particle_world,
                    b.particle_x,
                    b.particle_radius,
                    b.world_status,
                    b.world_rebuild,
                    *grid,
                    K,
                    b.tmp_count,
                    b.tmp_index,
                    b.tmp_shear,
                    b.tmp_state,
                    b.tmp_aux,
                ],
                outputs=[
                    b.nbr_count,
                    b.nbr_index,
                    b.nbr_shear,
                    b.nbr_state,
                    b.nbr_aux,
                    b.particle_x_ref,
                    b.particle_r_ref,
                    b.cell_count,
                ],
                device=d,
            )
        if N and b.any_capillary:
            wp.launch(
                kc.eval_bridges,
                N,
                inputs=[
                    b.particle_world,
                    b.particle_active,
                    b.particle_x,
                    b.particle_radius,
                    b.particle_nbridge,
                    b.world_status,
                    b.world_capillary,
                    b.world_water_content,
                    b.world_theta,
                    K,
                    b.nbr_count,
                    b.nbr_index,
                ],
                outputs=[b.nbr_state, b.particle_nbridge_next],
                device=d,
            )
        if N:
            wp.launch(
                self.contact_kernel,
                N,
                inputs=[
                    b.particle_world,
                    b.particle_active,
                    b.particle_x,
                    b.particle_v,
                    b.particle_w,
                    b.particle_radius,
                    b.particle_radius0,
                    b.particle_growth,
                    b.world_status,
                    b.world_law,
                    b.world_modulus,
                    b.world_kn_ks,
                    b.world_beta_n,
                    b.world_beta_s,
                    b.world_mu_now,
                    b.world_mu_wall_now,
                    b.world_density,
                    b.world_thickness,
                    b.world_mass_model,
                    b.world_dashpot,
                    b.world_dt,
                    b.world_overlap_limit,
                    b.world_capillary,
                    b.world_water_content,
                    b.world_gamma,
                    b.world_theta,
                    b.world_vdw,
                    b.world_hamaker,
                    b.world_z0,
                    b.world_vdw_law,
                    b.world_wall_cohesion,
                    b.world_exponent,
                    b.world_tau,
                    b.world_relax_ratio,
                    b.world_mu_roll,
                    b.world_adhesion,
                    b.world_ext_on,
                    b.world_time_scale,
                    b.world_contact_law,
                    b.world_poisson,
                    b.world_wall_start,
                    b.world_wall_count,
                    b.wall_p0,
                    b.wall_p1,
                    b.wall_v,
                    b.wall_active,
                    b.wall_mu,
                    K,
                    b.nbr_count,
                    b.nbr_index,
                    b.nbr_state,
                    b.particle_nbridge_next,
                ],
                outputs=[
                    b.nbr_shear,
                    b.nbr_aux,
                    b.pw_id,
                    b.pw_shear,
                    b.pw_state,
                    b.pw_aux,
                    b.particle_nbridge,
                    b.particle_f,
                    b.particle_t,
                    b.particle_ncontact,
                    b.particle_fsum,
                    b.pair_f,
                    b.pair_t,
                    b.pair_n,
                    b.pair_fsum,
                    b.wall_f,
                    b.world_fail,
                ],
                device=d,
            )
            if b.bonds is not None:
                launch_bonds(b, d)  # bond forces add to the contacts' before the integrator reads them
            wp.launch(
                ki.integrate_particles,
                N,
                inputs=[
                    b.particle_world,
                    b.particle_radius0,
                    b.particle_growth,
                    b.particle_f,
                    b.particle_t,
                    b.world_status,
                    b.world_dt,
                    b.world_gravity_now,
                    b.world_alpha_now,
                    b.world_density,
                    b.world_thickness,
                    b.world_mass_model,
                    b.world_rotation,
                    b.world_radius_scale,
                    b.world_lo,
                    b.world_hi,
                    b.world_escape_remove,
                    b.particle_x_ref,
                    b.particle_r_ref,
                    b.world_skin,
                ],
                outputs=[
                    b.particle_active,
                    b.particle_x,
                    b.particle_x_lo,
                    b.particle_v,
                    b.particle_w,
                    b.particle_radius,
                    b.world_rebuild_next,
                    b.world_fail,
                ],
                device=d,
            )
        wp.launch(freeze_failed_worlds, W, inputs=[b.world_fail], outputs=[b.world_status], device=d)
        if self.world_update is not None:
            self.world_update(self)
        wp.launch(
            advance_world_time,
            W,
            inputs=[
                b.world_status,
                b.world_dt,
                b.world_wall_start,
                b.world_wall_count,
                b.wall_anchor0,
                b.wall_anchor1,
                b.wall_t0,
                b.wall_v,
                b.world_max_steps,
            ],
            outputs=[
                b.world_time,
                b.world_step,
                b.world_rebuild_next,
                b.world_rebuild,
                b.wall_p0,
                b.wall_p1,
                b.world_fail,
            ],
            device=d,
        )

    def rebuild_neighbors(self) -> None:
        """Rebuild every world's neighbour rows at the next step.

        Call it after writing particle positions, radii or activity from the host: the
        engine tests for a rebuild where it moves particles (in the integrator), so it does
        not see a host's writes by itself.
        """
        self.b.world_rebuild.fill_(1)

    def steps(self, n: int) -> None:
        """Advance exactly ``n`` steps, replaying captured graphs of at most ``GRAPH_STEPS`` steps.

        On CUDA a CUDA graph; on CPU Warp records the launches and replays them in C++,
        bit-identical to stepping from Python and much faster for small worlds (a step's
        launches from Python cost more than their work). A graph is kept per length, so a
        run of equal chunks captures once.
        """
        n = int(n)
        if n <= 0:
            return
        whole, rest = divmod(n, GRAPH_STEPS)
        for length in [GRAPH_STEPS] * whole + ([rest] if rest else []):
            wp.capture_launch(self._graph_of(length))
        self.steps_taken += n

    def _graph_of(self, length: int):
        g = self._graphs.get(length)
        if g is None:
            if len(self._graphs) >= 4:  # callers use one or two lengths; bound the rest
                self._graphs.pop(next(iter(self._graphs)))
            # recording does not run the steps; modules load as they are first launched
            # (CUDA drivers before 12.3 cannot: Warp then loads them all before capture)
            with wp.ScopedCapture(device=self.device) as cap:
                for _ in range(length):
                    self.step()
            g = self._graphs[length] = cap.graph
        return g

    def run(self, max_steps: int, chunk: int = 200, progress: Callable[[np.ndarray], None] | None = None) -> float:
        """Run until every world is done or failed, or ``max_steps``; returns wall time [s]."""
        t0 = time.perf_counter()
        while self.steps_taken < max_steps:
            self.steps(min(chunk, max_steps - self.steps_taken))
            status = self.b.world_status.numpy()
            if progress is not None:
                progress(status)
            if np.all(status != RUNNING):
                break
        wp.synchronize_device(self.device)
        return time.perf_counter() - t0

    def failure_reasons(self) -> list[str | None]:
        status = self.b.world_status.numpy()
        fail = self.b.world_fail.numpy()
        laws = self.b.world_contact_law.numpy()
        out = []
        for s, f, law in zip(status, fail, laws):
            if s == FAILED or f:
                if int(f) == 2 and law == CONTACT_LAW_CODES["tatara"]:
                    out.append(TATARA_OVERLAP_REASON)
                    continue
                out.append(FAIL_REASONS.get(int(f), f"failure code {int(f)}"))
            elif s == RUNNING:
                out.append(FAIL_REASONS[6])
            else:
                out.append(None)
        return out
