"""Per-world cell lists and Verlet neighbour rows.

Each world has its own cell grid (no cell is shared between worlds, so no contact can
cross worlds, and no world is placed beside another in space). A world rebuilds its
rows only when one of its particles has moved, or grown, by more than half the skin.
Rows are sorted by partner index, so the force sum runs in an order that depends only
on the world's own particles: results are identical whatever else shares the batch,
and whenever the rebuild happens (partners out of contact add exact zeros).
"""

import warp as wp

wp.set_module_options({"enable_backward": False})  # no gradients are taken: skip compiling the adjoint kernels

RUNNING = wp.constant(0)
FAIL_CELL_OVERFLOW = wp.constant(5)
FAIL_ROW_OVERFLOW = wp.constant(4)
ROW_MAX = wp.constant(16)  # the most partners a neighbour row can hold (Batch's row_capacity is at most this)


@wp.func
def needs_rebuild(x: wp.vec2, r: float, x_ref: wp.vec2, r_ref: float, skin: float):
    """True once a particle has moved, or grown, by more than half the skin since its row was built."""
    return wp.length(x - x_ref) + (r - r_ref) > 0.5 * skin


@wp.func
def cell_coord(x: wp.vec2, lo: wp.vec2, size: float, nx: int, ny: int):
    cx = wp.clamp(int(wp.floor((x[0] - lo[0]) / size)), 0, nx - 1)
    cy = wp.clamp(int(wp.floor((x[1] - lo[1]) / size)), 0, ny - 1)
    return wp.vec2i(cx, cy)


@wp.kernel
def bin_particles(
    particle_world: wp.array(dtype=int),
    particle_active: wp.array(dtype=int),
    particle_x: wp.array(dtype=wp.vec2),
    world_status: wp.array(dtype=int),
    world_rebuild: wp.array(dtype=int),
    world_grid_lo: wp.array(dtype=wp.vec2),
    world_grid_n: wp.array(dtype=wp.vec2i),
    world_cell_size: wp.array(dtype=float),
    world_cell_start: wp.array(dtype=int),
    cell_capacity: int,
    particle_count: int,
    # outputs
    cell_count: wp.array(dtype=int),
    cell_items: wp.array(dtype=int),
    world_fail: wp.array(dtype=int),
    wall_f: wp.array(dtype=wp.vec2),
):
    i = wp.tid()
    # the wall forces are summed afresh each step; zeroing them here, in the step's first
    # launch (over max(particles, walls) threads), saves a launch of their own
    if i < wall_f.shape[0]:
        wall_f[i] = wp.vec2(0.0, 0.0)
    if i >= particle_count:
        return
    w = particle_world[i]
    if world_rebuild[w] == 0 or world_status[w] != RUNNING or particle_active[i] == 0:
        return
    gn = world_grid_n[w]
    cc = cell_coord(particle_x[i], world_grid_lo[w], world_cell_size[w], gn[0], gn[1])
    c = world_cell_start[w] + cc[1] * gn[0] + cc[0]
    slot = wp.atomic_add(cell_count, c, 1)
    if slot < cell_capacity:
        cell_items[c * cell_capacity + slot] = i
    else:
        wp.atomic_max(world_fail, w, FAIL_CELL_OVERFLOW)


@wp.kernel
def build_neighbor_rows(
    particle_world: wp.array(dtype=int),
    particle_active: wp.array(dtype=int),
    particle_x: wp.array(dtype=wp.vec2),
    particle_radius: wp.array(dtype=float),
    world_status: wp.array(dtype=int),
    world_rebuild: wp.array(dtype=int),
    world_grid_lo: wp.array(dtype=wp.vec2),
    world_grid_n: wp.array(dtype=wp.vec2i),
    world_cell_size: wp.array(dtype=float),
    world_cell_start: wp.array(dtype=int),
    world_skin: wp.array(dtype=float),
    world_range: wp.array(dtype=float),
    cell_capacity: int,
    cell_count: wp.array(dtype=int),
    cell_items: wp.array(dtype=int),
    row_capacity: int,
    nbr_count: wp.array(dtype=int),
    nbr_index: wp.array(dtype=int),
    nbr_shear: wp.array(dtype=float),
    nbr_state: wp.array(dtype=int),
    nbr_aux: wp.array(dtype=wp.vec2),
    # outputs
    tmp_count: wp.array(dtype=int),
    tmp_index: wp.array(dtype=int),
    tmp_shear: wp.array(dtype=float),
    tmp_state: wp.array(dtype=int),
    tmp_aux: wp.array(dtype=wp.vec2),
    world_fail: wp.array(dtype=int),
):
    i = wp.tid()
    w = particle_world[i]
    if world_rebuild[w] == 0 or world_status[w] != RUNNING:
        return
    base = i
    stride = particle_world.shape[0]  # rows are stored slot-major: slot s of particle i at s*N + i (coalesced)
    if particle_active[i] == 0:
        tmp_count[i] = 0
        return
    xi = particle_x[i]
    ri = particle_radius[i]
    gn = world_grid_n[w]
    cc = cell_coord(xi, world_grid_lo[w], world_cell_size[w], gn[0], gn[1])
    reach = world_skin[w] + world_range[w]
    # the row is built and kept sorted by partner index in a local vector (registers or
    # thread-local memory), not in the strided global rows: the insertion sort's chain of
    # dependent reads and writes then stays on the chip. Sorted rows make the summation
    # order depend on this world only, and let one merge walk carry the history over.
    row = wp.vector(length=ROW_MAX, dtype=int)
    cnt = int(0)
    for dy in range(-1, 2):
        for dx in range(-1, 2):
            cx = cc[0] + dx
            cy = cc[1] + dy
            if cx >= 0 and cx < gn[0] and cy >= 0 and cy < gn[1]:
                c = world_cell_start[w] + cy * gn[0] + cx
                m = wp.min(cell_count[c], cell_capacity)
                for k in range(m):
                    j = cell_items[c * cell_capacity + k]
                    if j != i:
                        if wp.length(particle_x[j] - xi) < ri + particle_radius[j] + reach:
                            if cnt < row_capacity:
                                p = cnt
                                while p > 0 and row[p - 1] > j:
                                    row[p] = row[p - 1]
                                    p -= 1
                                row[p] = j
                                cnt += 1
                            else:
                                wp.atomic_max(world_fail, w, FAIL_ROW_OVERFLOW)
    old_n = nbr_count[i]
    q = int(0)
    for s in range(cnt):
        j = row[s]
        sh = float(0.0)
        st = int(0)
        ax = wp.vec2(0.0, 0.0)
        while q < old_n and nbr_index[base + q * stride] < j:
            q += 1
        if q < old_n and nbr_index[base + q * stride] == j:
            sh = nbr_shear[base + q * stride]
            st = nbr_state[base + q * stride]
            ax = nbr_aux[base + q * stride]
        tmp_index[base + s * stride] = j
        tmp_shear[base + s * stride] = sh
        tmp_state[base + s * stride] = st
        tmp_aux[base + s * stride] = ax
    tmp_count[i] = cnt


@wp.kernel
def commit_neighbor_rows(
    particle_world: wp.array(dtype=int),
    particle_x: wp.array(dtype=wp.vec2),
    particle_radius: wp.array(dtype=float),
    world_status: wp.array(dtype=int),
    world_rebuild: wp.array(dtype=int),
    world_grid_lo: wp.array(dtype=wp.vec2),
    world_grid_n: wp.array(dtype=wp.vec2i),
    world_cell_size: wp.array(dtype=float),
    world_cell_start: wp.array(dtype=int),
    row_capacity: int,
    tmp_count: wp.array(dtype=int),
    tmp_index: wp.array(dtype=int),
    tmp_shear: wp.array(dtype=float),
    tmp_state: wp.array(dtype=int),
    tmp_aux: wp.array(dtype=wp.vec2),
    # outputs
    nbr_count: wp.array(dtype=int),
    nbr_index: wp.array(dtype=int),
    nbr_shear: wp.array(dtype=float),
    nbr_state: wp.array(dtype=int),
    nbr_aux: wp.array(dtype=wp.vec2),
    particle_x_ref: wp.array(dtype=wp.vec2),
    particle_r_ref: wp.array(dtype=float),
    cell_count: wp.array(dtype=int),
):
    i = wp.tid()
    w = particle_world[i]
    if world_rebuild[w] == 0 or world_status[w] != RUNNING:
        return
    # the rows are built, so the cells are done with: each particle empties its own, which
    # leaves the whole grid empty for the next rebuild without a pass over every cell
    gn = world_grid_n[w]
    cc = cell_coord(particle_x[i], world_grid_lo[w], world_cell_size[w], gn[0], gn[1])
    cell_count[world_cell_start[w] + cc[1] * gn[0] + cc[0]] = 0
    n = tmp_count[i]
    base = i
    stride = particle_world.shape[0]  # rows are stored slot-major: slot s of particle i at s*N + i (coalesced)
    for s in range(n):
        nbr_index[base + s * stride] = tmp_index[base + s * stride]
        nbr_shear[base + s * stride] = tmp_shear[base + s * stride]
        nbr_state[base + s * stride] = tmp_state[base + s * stride]
        nbr_aux[base + s * stride] = tmp_aux[base + s * stride]
    nbr_count[i] = n
    particle_x_ref[i] = particle_x[i]
    particle_r_ref[i] = particle_radius[i]


def _grid(m) -> list:
    return [m.world_grid_lo, m.world_grid_n, m.world_cell_size, m.world_cell_start]


def launch_bin_particles(m, st) -> None:
    """Bin the particles of the worlds that rebuild (and clear the wall forces: one launch fewer)."""
    wp.launch(
        bin_particles,
        max(m.particle_count, m.wall_count),
        inputs=[
            m.particle_world,
            st.particle_active,
            st.particle_x,
            st.world_status,
            st.world_rebuild,
            *_grid(m),
            m.cell_capacity,
            m.particle_count,
        ],
        outputs=[st.cell_count, st.cell_items, st.world_fail, st.wall_f],
        device=m.device,
    )


def launch_build_neighbor_rows(m, st) -> None:
    """New rows of the rebuilding worlds into ``tmp_*``, carrying each kept contact's history."""
    wp.launch(
        build_neighbor_rows,
        m.particle_count,
        inputs=[
            m.particle_world,
            st.particle_active,
            st.particle_x,
            st.particle_radius,
            st.world_status,
            st.world_rebuild,
            *_grid(m),
            m.world_skin,
            m.world_range,
            m.cell_capacity,
            st.cell_count,
            st.cell_items,
            m.row_capacity,
            st.nbr_count,
            st.nbr_index,
            st.nbr_shear,
            st.nbr_state,
            st.nbr_aux,
        ],
        outputs=[st.tmp_count, st.tmp_index, st.tmp_shear, st.tmp_state, st.tmp_aux, st.world_fail],
        device=m.device,
    )


def launch_commit_neighbor_rows(m, st) -> None:
    """The rebuilt rows become the rows (and the reference positions of the skin test)."""
    wp.launch(
        commit_neighbor_rows,
        m.particle_count,
        inputs=[
            m.particle_world,
            st.particle_x,
            st.particle_radius,
            st.world_status,
            st.world_rebuild,
            *_grid(m),
            m.row_capacity,
            st.tmp_count,
            st.tmp_index,
            st.tmp_shear,
            st.tmp_state,
            st.tmp_aux,
        ],
        outputs=[
            st.nbr_count,
            st.nbr_index,
            st.nbr_shear,
            st.nbr_state,
            st.nbr_aux,
            st.particle_x_ref,
            st.particle_r_ref,
            st.cell_count,
        ],
        device=m.device,
    )
