"""Contact-force statistics for output: per-region sums and a binned field.

Forces are recomputed from the state, not taken from the dynamics: for a contact
(i < j) with overlap δ = R_i + R_j - |x_j - x_i| > 0, F_n = k_n δ (the spring, or the
``tatara`` law's elastic force; the
dashpot is left out so that a packing at rest and one in motion are measured alike)
and F_s the stored shear history, so |F| = sqrt(F_n² + F_s²). Each contact is
assigned to the first region whose box holds its contact point
x_c = x_i + n (R_i - δ/2). Sums use float atomics: they are outputs, never fed back.

Per region and sample the kernel adds (Σ|F|, count, Σ|f_x|, Σ|f_y|); the force-chain
component ratio (seed eq 5.1) is then μ_c = (Σ|f_y| - Σ|f_x|)/(Σ|f_y| + Σ|f_x|).
"""

from __future__ import annotations

import numpy as np
import warp as wp

from ..contact import normal_stiffness, perp
from ..contact_tatara import CONTACT_TATARA, tatara_contact
from .contact import closest_on_segment

wp.set_module_options({"enable_backward": False})  # no gradients are taken: skip compiling the adjoint kernels

__all__ = [
    "eval_contact_stats",
    "track_largest_overlap",
    "ContactSampler",
    "force_chain_ratio",
]


@wp.func
def box_holds(b: wp.vec4, p: wp.vec2):
    return p[0] >= b[0] and p[0] <= b[2] and p[1] >= b[1] and p[1] <= b[3]


@wp.kernel
def eval_contact_stats(
    particle_world: wp.array(dtype=int),
    particle_active: wp.array(dtype=int),
    particle_x: wp.array(dtype=wp.vec2),
    particle_radius: wp.array(dtype=float),
    world_law: wp.array(dtype=int),
    world_modulus: wp.array(dtype=float),
    world_thickness: wp.array(dtype=float),
    world_contact_law: wp.array(dtype=int),
    world_poisson: wp.array(dtype=float),
    nbr_count: wp.array(dtype=int),
    nbr_index: wp.array(dtype=int),
    nbr_shear: wp.array(dtype=float),
    world_sample_slot: wp.array(dtype=int),
    world_field_from: wp.array(dtype=int),
    region_box: wp.array(dtype=wp.vec4),
    region_count: int,
    sample_capacity: int,
    field_lo: wp.array(dtype=wp.vec2),
    field_bin: wp.array(dtype=wp.vec2),
    field_n: wp.array(dtype=wp.vec2i),
    field_capacity: int,
    # outputs
    region_stats: wp.array(dtype=wp.vec4),
    field_stats: wp.array(dtype=wp.vec2),
):
    i = wp.tid()
    w = particle_world[i]
    k = world_sample_slot[w]
    if k < 0 or particle_active[i] == 0:
        return
    xi = particle_x[i]
    ri = particle_radius[i]
    law = world_law[w]
    E = world_modulus[w]
    th = world_thickness[w]
    base = i
    stride = particle_world.shape[0]  # rows are stored slot-major: slot s of particle i at s*N + i (coalesced)
    in_field = k >= world_field_from[w]
    gn = field_n[w]
    flo = field_lo[w]
    fb = field_bin[w]
    for s in range(nbr_count[i]):
        j = nbr_index[base + s * stride]
        if j <= i or particle_active[j] == 0:
            continue
        rj = particle_radius[j]
        d = particle_x[j] - xi
        dist = wp.length(d)
        delta = ri + rj - dist
        if delta <= 0.0 or dist <= 0.0:
            continue
        n = d / dist
        fn = normal_stiffness(law, E, ri, rj, th) * delta
        if world_contact_law[w] == CONTACT_TATARA:
            fn = tatara_contact(delta, ri, rj, 0, E, world_poisson[w], th)[0]  # i < j: the dynamics' canonical order
        fs = nbr_shear[base + s * stride]
        fvec = -fn * n + fs * perp(n)
        mag = wp.sqrt(fn * fn + fs * fs)
        c = xi + n * (ri - 0.5 * delta)
        for r in range(region_count):
            if box_holds(region_box[w * region_count + r], c):
                slot = (w * sample_capacity + k) * region_count + r
                wp.atomic_add(region_stats, slot, wp.vec4(mag, 1.0, wp.abs(fvec[0]), wp.abs(fvec[1])))
                break
        if in_field:
            bx = int(wp.floor((c[0] - flo[0]) / fb[0]))
            by = int(wp.floor((c[1] - flo[1]) / fb[1]))
            if bx >= 0 and bx < gn[0] and by >= 0 and by < gn[1]:
                wp.atomic_add(field_stats, w * field_capacity + by * gn[0] + bx, wp.vec2(mag, 1.0))


@wp.kernel
def track_largest_overlap(
    particle_world: wp.array(dtype=int),
    particle_active: wp.array(dtype=int),
    particle_x: wp.array(dtype=wp.vec2),
    particle_radius: wp.array(dtype=float),
    world_track: wp.array(dtype=int),
    nbr_count: wp.array(dtype=int),
    nbr_index: wp.array(dtype=int),
    world_wall_start: wp.array(dtype=int),
    world_wall_count: wp.array(dtype=int),
    wall_p0: wp.array(dtype=wp.vec2),
    wall_p1: wp.array(dtype=wp.vec2),
    wall_active: wp.array(dtype=int),
    # outputs
    world_overlap_max: wp.array(dtype=float),
):
    """Raise each tracked world's largest overlap over the smaller radius, δ/min(R_a, R_b) [-]
    (a wall counts as a disc of the particle's radius), to its value in the present state.

    The contact kernel fails a world above ``overlap_limit``; this shows how close a world
    that did not fail came, at the steps where a scenario launches it."""
    i = wp.tid()
    w = particle_world[i]
    if world_track[w] == 0 or particle_active[i] == 0:
        return
    xi = particle_x[i]
    ri = particle_radius[i]
    worst = float(0.0)
    stride = particle_world.shape[0]
    for s in range(nbr_count[i]):
        j = nbr_index[i + s * stride]
        if j <= i or particle_active[j] == 0:
            continue
        rj = particle_radius[j]
        delta = ri + rj - wp.length(particle_x[j] - xi)
        worst = wp.max(worst, delta / wp.min(ri, rj))
    ws = world_wall_start[w]
    for k in range(world_wall_count[w]):
        if wall_active[ws + k] != 0:
            d = wp.length(closest_on_segment(xi, wall_p0[ws + k], wall_p1[ws + k]) - xi)
            worst = wp.max(worst, (ri - d) / ri)
    if worst > 0.0:
        wp.atomic_max(world_overlap_max, w, worst)


def force_chain_ratio(sum_fx, sum_fy):
    """μ_c = (Σ|f_y| - Σ|f_x|)/(Σ|f_y| + Σ|f_x|) (seed eq 5.1); NaN where there is no force."""
    fx = np.asarray(sum_fx, dtype=float)
    fy = np.asarray(sum_fy, dtype=float)
    tot = fx + fy
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(tot > 0, (fy - fx) / np.where(tot > 0, tot, 1.0), np.nan)


class ContactSampler:
    """Output arrays and the launch of :func:`eval_contact_stats` for a :class:`~gelsweep.engine.model.Batch`.

    ``regions``: boxes (x0, y0, x1, y1) [m], shape (worlds, R, 4); ``samples``: slots per
    world; ``field``: per world ((x0, y0), (x1, y1), (nx, ny)) of the binned field, and
    ``field_from``: first sample slot that adds to the field, per world.
    """

    def __init__(self, batch, regions: np.ndarray, samples: int, field: list, field_from: np.ndarray):
        d = batch.device
        W = batch.world_count
        regions = np.asarray(regions, dtype=np.float32)
        self.b = batch
        self.region_count = R = regions.shape[1]
        self.samples = S = int(samples)
        self.field_n = np.array([f[2] for f in field], dtype=np.int32)
        self.field_capacity = F = int(max(1, (self.field_n[:, 0] * self.field_n[:, 1]).max()))
        lo = np.array([f[0] for f in field], dtype=np.float32)
        hi = np.array([f[1] for f in field], dtype=np.float32)
        self.field_lo_np = lo.astype(float)
        self.field_bin_np = ((hi - lo) / self.field_n).astype(float)
        self.region_box = wp.array(regions.reshape(W * R, 4), dtype=wp.vec4, device=d)
        self.field_lo = wp.array(lo, dtype=wp.vec2, device=d)
        self.field_bin = wp.array((hi - lo) / self.field_n, dtype=wp.vec2, device=d)
        self.field_n_d = wp.array(self.field_n, dtype=wp.vec2i, device=d)
        self.field_from = wp.array(np.asarray(field_from, dtype=np.int32), dtype=int, device=d)
        self.region_stats = wp.zeros(W * S * R, dtype=wp.vec4, device=d)
        self.field_stats = wp.zeros(W * F, dtype=wp.vec2, device=d)

    def launch(self, world_sample_slot) -> None:
        b = self.b
        if not b.particle_count:
            return
        wp.launch(
            eval_contact_stats,
            b.particle_count,
            inputs=[
                b.model.particle_world,
                b.state.particle_active,
                b.state.particle_x,
                b.state.particle_radius,
                b.model.world_law,
                b.model.world_modulus,
                b.model.world_thickness,
                b.model.world_contact_law,
                b.model.world_poisson,
                b.state.nbr_count,
                b.state.nbr_index,
                b.state.nbr_shear,
                world_sample_slot,
                self.field_from,
                self.region_box,
                self.region_count,
                self.samples,
                self.field_lo,
                self.field_bin,
                self.field_n_d,
                self.field_capacity,
            ],
            outputs=[self.region_stats, self.field_stats],
            device=b.device,
        )

    def read(self) -> tuple[np.ndarray, np.ndarray]:
        """Region sums, shape (worlds, samples, R, 4), and field sums, shape (worlds, F, 2)."""
        W = self.b.world_count
        rs = self.region_stats.numpy().reshape(W, self.samples, self.region_count, 4).astype(float)
        fs = self.field_stats.numpy().reshape(W, self.field_capacity, 2).astype(float)
        return rs, fs
