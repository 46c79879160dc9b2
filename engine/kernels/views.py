"""A batch's arrays as the scenarios' update kernels see them: four ``wp.struct`` views.

A scenario's per-world kernel (phases, genesis, loading) reads and writes the same arrays in
every walled scenario; these views pass them as four arguments instead of ~30, built once
per batch (:func:`scenario_views`). Each field is the batch's own array (no copy): a write
through a view is a write to the Model, State or Control array named in its comment.
"""

import warp as wp

__all__ = ["ParticleArrays", "MaterialArrays", "PhaseArrays", "WallArrays", "scenario_views"]


@wp.struct
class ParticleArrays:
    start: wp.array(dtype=int)  # model.world_particle_start: a world's first particle
    count: wp.array(dtype=int)  # model.world_particle_count
    radius0: wp.array(dtype=float)  # model.particle_radius0: full radius [m]
    active: wp.array(dtype=int)  # state.particle_active
    x: wp.array(dtype=wp.vec2)  # state.particle_x [m]
    v: wp.array(dtype=wp.vec2)  # state.particle_v [m/s]
    radius: wp.array(dtype=float)  # state.particle_radius [m]
    growth: wp.array(dtype=float)  # control.particle_growth: floater growth factor [-]
    f: wp.array(dtype=wp.vec2)  # state.particle_f: the step's contact force [N]
    ncontact: wp.array(dtype=int)  # state.particle_ncontact


@wp.struct
class MaterialArrays:
    density: wp.array(dtype=float)  # model.world_density [kg/m³]
    thickness: wp.array(dtype=float)  # model.world_thickness [m]
    mass_model: wp.array(dtype=int)  # model.world_mass_model
    gravity: wp.array(dtype=float)  # model.world_gravity [m/s²]
    mu: wp.array(dtype=float)  # model.world_mu: the test's friction [-]
    mu_wall: wp.array(dtype=float)  # model.world_mu_wall [-]
    alpha: wp.array(dtype=float)  # model.world_alpha: the test's local damping [-]


@wp.struct
class PhaseArrays:
    gravity_now: wp.array(dtype=float)  # control.world_gravity_now [m/s²]
    mu_now: wp.array(dtype=float)  # control.world_mu_now [-]
    mu_wall_now: wp.array(dtype=float)  # control.world_mu_wall_now [-]
    alpha_now: wp.array(dtype=float)  # control.world_alpha_now [-]
    radius_scale: wp.array(dtype=float)  # control.world_radius_scale: genesis growth [-]
    capillary: wp.array(dtype=int)  # control.world_capillary: on (1) or off
    vdw: wp.array(dtype=int)  # control.world_vdw: on (1) or off
    ext_on: wp.array(dtype=int)  # control.world_ext_on: model extensions act (1)
    time_scale: wp.array(dtype=float)  # control.world_time_scale: quasi-static speed-up [-]
    dt: wp.array(dtype=float)  # control.world_dt: the phase's time step [s]


@wp.struct
class WallArrays:
    anchor0: wp.array(dtype=wp.vec2)  # control.wall_anchor0 [m]
    anchor1: wp.array(dtype=wp.vec2)  # control.wall_anchor1 [m]
    t0: wp.array(dtype=wp.float64)  # control.wall_t0: when it left its anchor [s]
    v: wp.array(dtype=wp.vec2)  # control.wall_v [m/s]
    p0: wp.array(dtype=wp.vec2)  # control.wall_p0 [m]
    p1: wp.array(dtype=wp.vec2)  # control.wall_p1 [m]
    active: wp.array(dtype=int)  # control.wall_active
    mu: wp.array(dtype=float)  # control.wall_mu: own friction, < 0 the world's [-]
    f: wp.array(dtype=wp.vec2)  # state.wall_f: force on the wall [N]


# a field's array in the batch: the view's prefix + the field's name, in whichever of model,
# state and control holds it (a name in two groups would be ambiguous and is refused)
_PREFIX = {ParticleArrays: "particle_", MaterialArrays: "world_", PhaseArrays: "world_", WallArrays: "wall_"}
_RENAMED = {(ParticleArrays, "start"): "world_particle_start", (ParticleArrays, "count"): "world_particle_count"}


def _view(struct, batch):
    s = struct()
    groups = (batch.model, batch.state, batch.control)
    for field in struct.vars:
        name = _RENAMED.get((struct, field), _PREFIX[struct] + field)
        found = [getattr(g, name) for g in groups if hasattr(g, name)]
        if len(found) != 1:
            raise AttributeError(f"{struct.key}.{field}: batch array {name} found in {len(found)} groups, not 1")
        setattr(s, field, found[0])
    return s


def scenario_views(batch) -> tuple[ParticleArrays, MaterialArrays, PhaseArrays, WallArrays]:
    """The four views of ``batch`` (engine.model.Batch)."""
    return tuple(_view(struct, batch) for struct in (ParticleArrays, MaterialArrays, PhaseArrays, WallArrays))
