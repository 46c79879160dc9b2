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
from .kernels.views import WallArrays
from .large_strain import CONTACT_LAW_CODES
from .model import FAIL_REASONS, TATARA_OVERLAP_REASON, Batch, Control, Model, State

wp.set_module_options({"enable_backward": False})  # no gradients are taken: skip compiling the adjoint kernels

__all__ = ["Solver", "Simulator", "RUNNING", "DONE", "FAILED"]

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
def restart_wall_at_height(k: int, y: float, t: wp.float64, v: wp.vec2, walls: WallArrays):
    """Put horizontal wall ``k`` (platen, piston) at height ``y`` [m] at time ``t`` and
    move it on at ``v`` [m/s] from there (move_wall measures from this anchor)."""
    a0 = walls.anchor0[k]
    a1 = walls.anchor1[k]
    walls.anchor0[k] = wp.vec2(a0[0], y)
    walls.anchor1[k] = wp.vec2(a1[0], y)
    walls.p0[k] = wp.vec2(a0[0], y)
    walls.p1[k] = wp.vec2(a1[0], y)
    walls.t0[k] = t
    walls.v[k] = v


def launch_freeze_failed_worlds(m, st) -> None:
    """A world whose kernels raised a failure this step stops here (its status reads FAILED)."""
    wp.launch(freeze_failed_worlds, m.world_count, inputs=[st.world_fail], outputs=[st.world_status], device=m.device)


def launch_advance_world_time(m, st, c) -> None:
    """Each running world's clock and step count on by one step, its walls moved to the new time."""
    wp.launch(
        advance_world_time,
        m.world_count,
        inputs=[
            st.world_status,
            c.world_dt,
            m.world_wall_start,
            m.world_wall_count,
            c.wall_anchor0,
            c.wall_anchor1,
            c.wall_t0,
            c.wall_v,
            m.world_max_steps,
        ],
        outputs=[
            st.world_time,
            st.world_step,
            st.world_rebuild_next,
            st.world_rebuild,
            c.wall_p0,
            c.wall_p1,
            st.world_fail,
        ],
        device=m.device,
    )


class Solver:
    """One step of a :class:`Model`'s worlds: ``step(state, control)``.

    The stages, one launch each: cell lists and neighbour rows (where a world rebuilds),
    capillary bridges, contact forces, bonds, integration, the failure freeze, the scenario's
    hook, then each world's clock and walls. Each world's time step is its own
    (``control.world_dt``: genesis and test differ), so there is no step argument. The
    contact kernel is compiled with the model extensions and cohesion only where a world (or
    a wall's own friction) uses them.
    """

    def __init__(self, model: Model, bonds=None, wall_friction: bool = False):
        """``bonds``: the batch's BondArrays (None: none); ``wall_friction``: a scenario will give
        walls their own friction (``control.wall_mu``), which the extended kernel reads."""
        self.model = model
        self.bonds = bonds
        self.wall_friction = wall_friction or model.any_extension
        # a Simulator's recorded graphs keep the kernel they were recorded with: replace it
        # through Simulator.set_contact_kernel, which drops them
        self.contact_kernel = kc.contact_kernel(self.wall_friction, model.any_cohesion, model.device)

    def step(self, state: State, control: Control, world_update: Callable[[], None] | None = None) -> None:
        """Advance ``state`` by one step of each running world under ``control``; ``world_update``
        launches the scenario's per-world kernel after the integrator.

        ``state`` and ``control`` are the Batch's own: the bonds, the scenarios' struct views and
        their hooks hold that batch's arrays.
        """
        m = self.model
        if m.particle_count:
            kn.launch_bin_particles(m, state)
            kn.launch_build_neighbor_rows(m, state)
            kn.launch_commit_neighbor_rows(m, state)
            if m.any_capillary:
                kc.launch_eval_bridges(m, state, control)
            kc.launch_eval_contacts(self.contact_kernel, m, state, control)
            if self.bonds is not None:
                # bond forces add to the contacts' before the integrator reads them
                launch_bonds(m, state, control, self.bonds)
            ki.launch_integrate_particles(m, state, control)
        launch_freeze_failed_worlds(m, state)
        if world_update is not None:
            world_update()
        launch_advance_world_time(m, state, control)


class Simulator:
    """Drives a :class:`Batch`: its :class:`Solver`, captured graphs of many steps, the run
    loop and the failure reasons. ``world_update(sim)`` launches the scenario's per-world kernel."""

    def __init__(
        self, batch: Batch, world_update: Callable[[Simulator], None] | None = None, wall_friction: bool = False
    ):
        self.b = batch
        self.device = batch.device
        self._graphs: dict[int, wp.Graph] = {}
        self.world_update = world_update
        self.steps_taken = 0
        self._checked = False
        self.solver = Solver(batch.model, batch.bonds, wall_friction)

    def __setattr__(self, name, value):
        # a captured graph holds the callbacks it was recorded with: changing one drops the
        # graphs, so the next steps() records the new ones
        if name == "world_update" and "_graphs" in self.__dict__:
            self._graphs.clear()
        super().__setattr__(name, value)

    def set_contact_kernel(self, kernel) -> None:
        """Replace the contact kernel (benchmarks compare variants); recorded graphs are dropped."""
        self._graphs.clear()
        self.solver.contact_kernel = kernel

    def step(self) -> None:
        """One step of the batch (``Solver.step`` on its state and control), launched from Python."""
        if not self._checked:
            self._check_wall_friction()
        hook = self.world_update
        self.solver.step(self.b.state, self.b.control, None if hook is None else lambda: hook(self))

    def rebuild_neighbors(self) -> None:
        """Rebuild every world's neighbour rows at the next step.

        Call it after writing particle positions, radii or activity from the host: the
        engine tests for a rebuild where it moves particles (in the integrator), so it does
        not see a host's writes by itself.
        """
        self.b.state.world_rebuild.fill_(1)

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
            self._check_wall_friction()
            if len(self._graphs) >= 4:  # callers use one or two lengths; bound the rest
                self._graphs.pop(next(iter(self._graphs)))
            # recording does not run the steps; modules load as they are first launched
            # (CUDA drivers before 12.3 cannot: Warp then loads them all before capture)
            with wp.ScopedCapture(device=self.device) as cap:
                for _ in range(length):
                    self.step()
            g = self._graphs[length] = cap.graph
        return g

    def _check_wall_friction(self) -> None:
        # the plain kernel ignores a wall's own friction: a host write to control.wall_mu
        # without wall_friction=True would be dropped without a word. Checked where the
        # host's writes are seen: when a graph is recorded and at the first eager step
        c = self.b.control
        if not self.solver.wall_friction and self.b.model.wall_count and bool(np.any(c.wall_mu.numpy() >= 0)):
            raise ValueError(
                "control.wall_mu: a wall has its own friction; build the Simulator with wall_friction=True"
            )
        self._checked = True  # so the steps recorded next into a graph do not read the device

    def run(self, max_steps: int, chunk: int = 200, progress: Callable[[np.ndarray], None] | None = None) -> float:
        """Run until every world is done or failed, or ``max_steps``; returns wall time [s]."""
        t0 = time.perf_counter()
        while self.steps_taken < max_steps:
            self.steps(min(chunk, max_steps - self.steps_taken))
            status = self.b.state.world_status.numpy()
            if progress is not None:
                progress(status)
            if np.all(status != RUNNING):
                break
        wp.synchronize_device(self.device)
        return time.perf_counter() - t0

    def failure_reasons(self) -> list[str | None]:
        status = self.b.state.world_status.numpy()
        fail = self.b.state.world_fail.numpy()
        laws = self.b.model.world_contact_law.numpy()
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
