"""gelsweep beside YADE (and LAMMPS) on the same 2D packing and the same compression test, one CPU core each.

    python bench/peers.py --codes gelsweep,yade,lammps   # 1000 spheres; writes bench/results/peers_cpu.json
    python bench/peers.py --particles 400 --codes gelsweep,yade --json /tmp/p.json

Steps:

1. one packing of ``--particles`` spheres in a box of width L, written as the ``x,y,r`` CSV that
   gelsweep's ``packing=`` reads: by default made by YADE (gelsweep's radius distribution
   dropped as a loose cloud with the test's friction and damping: a frictional packing, which
   holds only if the re-settle keeps the friction), or by gelsweep's genesis (``--maker
   gelsweep``: grown and settled frictionless, dense);
2. each code loads that CSV, re-settles it under gravity with the test's friction and damping
   (gelsweep's own bounds), puts the top platen on the highest sphere, moves it down at the
   same speed, counts strain from the same seating stress (``--seating-factor`` × the gravity
   stress) and records σ = F_platen/(L t) against ε = Δh/H0 to ``--max-strain``;
3. the script prints each code's rate (particle-steps over the whole run, re-settle included,
   per wall-clock second and per CPU-second of the process; one core: Warp's CPU path is
   single-threaded; YADE runs with ``-j1`` and OMP_NUM_THREADS=1; LAMMPS as one serial
   process), the ratios, and the agreement of the curves: the relative difference of the
   modulus (least squares over 0 ≤ ε ≤ 0.1, gelsweep's own fit) and of the stress at a few
   strains (each the mean of the samples within ±0.005 of it, since a single sample carries
   the platen force's step-to-step noise), from each code's own seating and from gelsweep's
   seated height (``common_origin``); JSON to bench/results/. Exit status 0 only if every
   peer agrees within 10 % from its own seating.

The same test in each code (the mapping; docs/yade-comparison.md explains it):

- spheres in a monolayer: gelsweep ``mass_model=sphere`` (m = 4/3 ρπr³, I = 2/5 m r²);
  YADE spheres with ``blockedDOFs='zXY'``; LAMMPS ``dimension 2`` with ``atom_style sphere``,
  whose 2D ``set density`` still gives the sphere's mass 4/3 ρπr³;
- normal stiffness: YADE's FrictMat with one Young's modulus E gives every pair
  k_n = 2E R_a R_b/(R_a+R_b), and E R against a wall; gelsweep ``stiffness_law=harmonic`` with
  ``modulus`` = E is that law, walls included (a wall is a mirror sphere of the particle's
  radius). Shear: YADE's k_s = ν k_n with ``poisson`` ν = 1/``stiffness_ratio``;
- friction μ between grains, μ_w at walls (YADE takes the smaller friction angle of the two
  materials, so μ_w ≤ μ); no viscous dashpot (gelsweep ``cor=1``; YADE's CundallStrack law
  has none; LAMMPS hooke damping 0); Cundall local damping α (gelsweep ``local_damping``, YADE NewtonIntegrator
  ``damping``, LAMMPS ``fix damping/cundall`` defined after every other force fix: all on the
  whole force, gravity and the platen included);
- the same time step (gelsweep's: ``timestep_factor`` of its critical step) in every code;
- walls: bottom, left and right fixed, the top platen moving; stress over L·t with t the mean
  sphere diameter (gelsweep ``thickness``; YADE's force over L × the monolayer's thickness).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

# the test, in SI units: a 2D granular specimen (r = 0.2 mm, ±20 %) of frictional grains
BASE = {
    "radius": 0.2e-3,  # m
    "radius_spread": 0.2,  # -
    "density": 1140.0,  # kg/m^3
    "modulus": 1.0e5,  # Pa: YADE's Young's modulus E; k_n = E R ≈ 20 N/m for equal radii
    "stiffness_ratio": 2.0,  # k_n/k_s (YADE poisson 0.5)
    "friction": 0.5,  # -
    "wall_friction": 0.0,  # -
    "local_damping": 0.5,  # -
    "gravity": 9.81,  # m/s^2
    "timestep_factor": 0.2,  # -
    "strain_increment": 1e-3,  # -
    "settle_tolerance": 1e-3,  # -
}
STRAINS = (0.02, 0.05, 0.08, 0.1)  # where the stresses are compared
WINDOW = 0.005  # ± strain window of each stress comparison
TOLERANCE = 0.10  # agreement asked of the curves (issue: 10 %)
CHECK_STEPS = 100  # gelsweep's settle check period [steps]
MAKE_TOLERANCE = 1e-6  # unbalanced force / weight at which YADE's packing counts as made [-]
RECORD_STEPS = 10  # YADE/LAMMPS record period [steps] (gelsweep samples every step)


def geometry(n: int, porosity: float = 0.18, aspect: float = 0.6) -> tuple[float, float]:
    """Box width and genesis height [m] for n discs settling to about ``porosity``, H/L ≈ aspect."""
    r, s = BASE["radius"], BASE["radius_spread"]
    area = n * math.pi * r * r * (1 + s * s / 3) / (1 - porosity)
    width = math.sqrt(area / aspect)
    return width, 1.35 * area / width


def make_packing(n: int, folder: Path) -> tuple[Path, dict]:
    """One packing by gelsweep's genesis, as x,y,r CSV [m]; returns it and the box."""
    from gelsweep.engine import scenarios
    from gelsweep.engine.scenarios import Case
    from gelsweep.engine.scenarios.compression import make_packings

    width, height = geometry(n)
    params = scenarios.get("compression").validate(
        {
            **gelsweep_law(),
            "particles": n,
            "width": width,
            "height": height,
            "radius": BASE["radius"],
            "radius_spread": BASE["radius_spread"],
        }
    )
    (path,) = make_packings([Case("packing", params, 0)], "cpu", folder)
    return Path(path), {"width": width, "height": height}


def make_packing_yade(n: int, folder: Path) -> tuple[Path, dict]:
    """One packing made by YADE: gelsweep's radius distribution, dropped as a loose cloud with
    the test's friction and damping, settled by the same criterion; as x,y,r CSV [m].

    A frictional packing is looser than gelsweep's frictionless genesis makes, and it holds
    only if the re-settle keeps the friction (the outside check's case)."""
    from gelsweep.engine import scenarios
    from gelsweep.engine.genesis import random_radii
    from gelsweep.engine.params import material_from
    from gelsweep.engine.scenarios.common import time_steps

    rng = np.random.default_rng(0)
    r = random_radii(rng, n, BASE["radius"], BASE["radius_spread"])
    width, _ = geometry(n)
    cell = 2.05 * float(r.max())
    cols = int(width / cell)
    rows = -(-n // cols)
    pitch = width / cols
    k = np.arange(n)
    # a jittered grid, each sphere inside its cell: nothing overlaps at the start
    x = (k % cols + 0.5) * pitch + rng.uniform(-1, 1, n) * (0.5 * pitch - r)
    y = (k // cols + 0.5) * cell + rng.uniform(-1, 1, n) * (0.5 * cell - r)
    height = rows * cell
    cloud = folder / "cloud.csv"
    np.savetxt(cloud, np.column_stack([x, y, r]), delimiter=",", header="x,y,r", comments="", fmt="%.17g")
    mat = material_from(scenarios.get("compression").validate(gelsweep_law()))
    _, dt = time_steps(BASE["timestep_factor"], mat, float(r.min()), float(r.max()))
    fall = int(math.sqrt(2 * height / BASE["gravity"]) / dt)
    out = folder / "packing_yade.csv"
    # settled far below the test's tolerance: a frictional packing that still creeps would
    # go on creeping, differently, in each code's re-settle
    cfg = {
        **yade_material(width),
        "packing": str(cloud),
        "dt": dt,
        "check_steps": CHECK_STEPS,
        "min_settle_steps": 2 * fall,
        "max_settle_steps": 40 * fall,
        "settle_tolerance": MAKE_TOLERANCE,
        "make": True,
        "packing_out": str(out),
    }
    made = run_yade_script(cfg, folder, "make")
    print(
        f"YADE packing: settled in {made['settle_steps']} steps ({made['settle_wall_s']:.0f} s), unbalanced {made['settle_unbalanced']:.1e}"
    )
    return out, {"width": width, "height": height}


def gelsweep_law() -> dict:
    return {
        "stiffness_law": "harmonic",
        "modulus": BASE["modulus"],
        "mass_model": "sphere",
        "thickness": 2 * BASE["radius"],
        "cor": 1.0,  # no dashpot: YADE's FrictPhys has none
        "friction": BASE["friction"],
        "wall_friction": BASE["wall_friction"],
        "stiffness_ratio": BASE["stiffness_ratio"],
        "local_damping": BASE["local_damping"],
        "density": BASE["density"],
        "gravity": BASE["gravity"],
        "timestep_factor": BASE["timestep_factor"],
        "settle_tolerance": BASE["settle_tolerance"],
    }


def gelsweep_case(packing: Path, box: dict, mean_radius: float, speed: float, seat: float, max_strain: float):
    """The compression case gelsweep runs on the packing (validated parameters)."""
    from gelsweep.engine import scenarios
    from gelsweep.engine.scenarios import Case

    params = scenarios.get("compression").validate(
        {
            **gelsweep_law(),
            "packing": str(packing),
            "width": box["width"],
            "height": box["height"],
            "radius": mean_radius,
            "platen_speed": speed,
            "seating_stress": seat,
            "max_strain": max_strain,
            "strain_increment": BASE["strain_increment"],
        }
    )
    return Case("gelsweep", params, 0)


def test_setup(packing: Path, box: dict, inertial: float, max_strain: float, seating_factor: float) -> dict:
    """The test every code runs: time step, settle bounds, platen speed and seating stress [SI]."""
    from gelsweep.engine.genesis import read_packing
    from gelsweep.engine.scenarios.compression import _build

    x, r = read_packing(str(packing))
    top = float((x[:, 1] + r).max())
    porosity = 1 - float(np.sum(np.pi * r * r)) / (box["width"] * top)
    rho, g = BASE["density"], BASE["gravity"]
    # the seating stress: ``seating_factor`` × gelsweep's default, the mean gravity stress
    # ρg(1-n)H0/2, from the packing as written, given explicitly to every code. At the gravity
    # stress one protruding grain can carry the platen alone (at an overlap of a few % of r:
    # ``one_grain_seating_overlap``), so the strain origin is set by whichever grain sticks
    # out most after each code's re-settle, and moved 0.2-0.4 % of H0 between codes
    seat = seating_factor * 0.5 * rho * g * (1 - porosity) * top
    # the platen speed whose inertial number I = (v/H0) d sqrt(ρ/p) is ``inertial`` at the
    # gravity stress p, the lowest stress the specimen sees
    speed = inertial * top / (2 * float(r.mean()) * math.sqrt(rho * seating_factor / seat))
    # gelsweep's own time step and re-settle bounds for this case, which the peers copy: the
    # re-settle runs at least a fall time, then until the unbalanced force is below
    # settle_tolerance of the weight (checked every CHECK_STEPS) or to its step cap
    world = _build(gelsweep_case(packing, box, float(r.mean()), speed, seat, max_strain))
    gen = world.cfg["genesis"]
    assert gen["check_every"] == CHECK_STEPS
    dt = float(world.spec.dt)
    if abs(dt - float(gen["dt_test"])) > 1e-9 * dt:
        raise RuntimeError(
            "this gelsweep re-settles a packing at its genesis step; the peers are set up for one step throughout"
        )
    kn_max = BASE["modulus"] * float(r.max())
    return {
        "dt": dt,
        "platen_speed": speed,
        "seating_stress": seat,
        "seating_factor": seating_factor,
        "one_grain_seating_overlap": seat * box["width"] * 2 * BASE["radius"] / kn_max / float(r.mean()),
        "max_strain": max_strain,
        "particles": len(r),
        "mean_radius": float(r.mean()),
        "packing_porosity": porosity,
        "packing_top_m": top,
        "min_settle_steps": int(gen["min_settle_steps"]),
        "max_settle_steps": int(gen["max_settle_steps"]),
    }


def run_gelsweep(packing: Path, box: dict, test: dict) -> dict:
    import warp as wp

    from gelsweep.engine import scenarios

    wp.config.quiet = True
    wp.force_load(device="cpu")  # load every compiled module before the clock starts
    case = gelsweep_case(
        packing, box, test["mean_radius"], test["platen_speed"], test["seating_stress"], test["max_strain"]
    )
    c0 = time.process_time()
    (res,) = scenarios.get("compression").run([case], device="cpu")
    cpu = time.process_time() - c0
    if res.status != "done":
        raise RuntimeError(f"gelsweep case failed: {res.error}")
    m = res.metrics
    curve = res.series["stress_strain"]
    return {
        "particles": m["particle_count"],
        "steps": m["steps"],
        "wall_s": m["wall_time_s"],
        "particle_steps_per_s": m["particle_steps"] / m["wall_time_s"],
        "cpu_s": cpu,
        "particle_steps_per_cpu_s": m["particle_steps"] / cpu,
        "porosity": m["porosity_reached"],
        "height_m": m["height_m"],
        "dt_s": m["dt_s"],
        "settle_steps": m.get("resettle_steps"),
        "settle_unbalanced": m.get("resettle_unbalanced"),
        "strain": curve["strain"],
        "stress_Pa": curve["stress_Pa"],
    }


def yade_command() -> list[str]:
    for name in ("yade", "yadedaily"):
        if shutil.which(name):
            return [name, "-j1", "-n", "-x"]
    raise RuntimeError("YADE not found: apt-get install -y yade")


def yade_material(width: float) -> dict:
    """The YADE side's contact law, mass and walls [SI] (the mapping in the module docstring)."""
    return {
        "width": width,
        "stress_thickness": 2 * BASE["radius"],
        "modulus": BASE["modulus"],
        "shear_over_normal": 1.0 / BASE["stiffness_ratio"],
        "friction": BASE["friction"],
        "wall_friction": BASE["wall_friction"],
        "density": BASE["density"],
        "gravity": BASE["gravity"],
        "local_damping": BASE["local_damping"],
    }


def run_yade_script(cfg: dict, folder: Path, tag: str) -> dict:
    cfg_path, out_path = folder / f"yade_{tag}_cfg.json", folder / f"yade_{tag}_out.json"
    cfg_path.write_text(json.dumps(cfg))
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.run(
        yade_command() + [str(ROOT / "bench" / "peers_yade.py"), str(cfg_path), str(out_path)],
        env=env,
        cwd=folder,
        capture_output=True,
        text=True,
        timeout=3600,
    )
    if proc.returncode != 0 or not out_path.exists():
        raise RuntimeError(f"YADE failed ({proc.returncode}): {proc.stdout[-2000:]}{proc.stderr[-2000:]}")
    out = json.loads(out_path.read_text())
    out["version"] = next((ln.split()[-1] for ln in proc.stdout.splitlines() if ln.startswith("Welcome to Yade")), "?")
    return out


def run_yade(packing: Path, box: dict, test: dict, folder: Path) -> dict:
    cfg = {
        **yade_material(box["width"]),
        "packing": str(packing),
        "dt": test["dt"],
        "check_steps": CHECK_STEPS,
        "min_settle_steps": test["min_settle_steps"],
        "max_settle_steps": test["max_settle_steps"],
        "settle_tolerance": BASE["settle_tolerance"],
        "platen_speed": test["platen_speed"],
        "seating_stress": test["seating_stress"],
        "max_strain": test["max_strain"],
        "record_steps": RECORD_STEPS,
    }
    out = run_yade_script(cfg, folder, "test")
    out["particle_steps_per_s"] = out["particles"] * out["steps"] / out["wall_s"]
    out["particle_steps_per_cpu_s"] = out["particles"] * out["steps"] / out["cpu_s"]
    return out


LAMMPS_TYPES = 16  # radius classes: LAMMPS takes its pair and wall coefficients per atom type


def load_lammps():
    """The PyPI ``lammps`` package; its library links MPICH's libmpi.so.12 (PyPI ``mpich``)."""
    import ctypes

    for lib in (Path(sys.prefix) / "lib" / "libmpi.so.12",):
        if lib.exists():
            ctypes.CDLL(str(lib), mode=ctypes.RTLD_GLOBAL)
    import lammps

    return lammps


def run_lammps(packing: Path, box: dict, test: dict, folder: Path) -> dict:
    """The same test in LAMMPS: dimension 2, atom_style sphere, pair granular hooke + linear_history.

    LAMMPS's ``hooke`` spring is one k_n per pair of atom types, so the spheres are put in
    ``LAMMPS_TYPES`` radius classes and each pair of classes gets 2E R_i R_j/(R_i+R_j) at the
    classes' mean radii (each wall, one fix per class, E R_i): within ±1.3 % of every pair's
    own value for 16 classes over r ± 20 %. Cundall damping is ``fix damping/cundall`` (on the
    whole force, gravity included, as in gelsweep and YADE); the platen is a moving plane region
    (``fix wall/gran/region``), its force the sum of its contact forces (``contacts``).
    """
    from gelsweep.engine.genesis import read_packing

    lammps = load_lammps()
    x, r = read_packing(str(packing))
    n = len(r)
    E, kr, mu, mu_w = BASE["modulus"], BASE["stiffness_ratio"], BASE["friction"], BASE["wall_friction"]
    rho, g, L, dt = BASE["density"], BASE["gravity"], box["width"], test["dt"]
    edges = np.linspace(r.min(), r.max(), LAMMPS_TYPES + 1)
    kind = np.clip(np.searchsorted(edges, r, side="right") - 1, 0, LAMMPS_TYPES - 1)
    rk = np.array(
        [r[kind == k].mean() if np.any(kind == k) else 0.5 * (edges[k] + edges[k + 1]) for k in range(LAMMPS_TYPES)]
    )
    lmp = lammps.lammps(cmdargs=["-log", "none", "-screen", "none", "-nocite"])
    cmd = lmp.command
    H, d = box["height"], 2 * float(r.max())
    for c in (
        "units si",
        "dimension 2",
        "atom_style sphere",
        "atom_modify map array",
        "boundary f f p",
        "newton off",
        "comm_modify vel yes",
        f"region box block {-4 * d} {L + 4 * d} {-4 * d} {1.6 * H} {-d} {d} units box",
        f"create_box {LAMMPS_TYPES} box",
    ):
        cmd(c)
    for i in range(n):
        cmd(f"create_atoms {kind[i] + 1} single {float(x[i, 0])!r} {float(x[i, 1])!r} 0 units box")
        # LAMMPS gives a 2D sphere the sphere's mass, 4/3 πr³ρ (checked: set density)
        cmd(f"set atom {i + 1} diameter {float(2 * r[i])!r} density {float(rho)!r}")
    cmd("pair_style granular")
    for a in range(LAMMPS_TYPES):
        for b in range(a, LAMMPS_TYPES):
            kn = 2 * E * rk[a] * rk[b] / (rk[a] + rk[b])
            cmd(
                f"pair_coeff {a + 1} {b + 1} hooke {float(kn)!r} 0.0 tangential linear_history {float(kn / kr)!r} 0.0 {float(mu)!r}"
            )
    for k in range(LAMMPS_TYPES):
        kn = E * rk[k]
        law = f"granular hooke {float(kn)!r} 0.0 tangential linear_history {float(kn / kr)!r} 0.0 {float(mu_w)!r}"
        cmd(f"group c{k} type {k + 1}")
        cmd(f"fix side{k} c{k} wall/gran {law} xplane 0.0 {float(L)!r}")
        cmd(f"fix floor{k} c{k} wall/gran {law} yplane 0.0 NULL")
    cmd(f"neighbor {float(0.2 * float(r.min()))!r} bin")
    cmd("neigh_modify delay 0 every 1 check yes")
    cmd(f"fix grav all gravity {float(g)!r} vector 0 -1 0")
    cmd(f"fix damp all damping/cundall {float(BASE['local_damping'])!r} {float(BASE['local_damping'])!r}")
    cmd("fix move all nve/sphere")
    cmd("fix plane all enforce2d")
    cmd(f"timestep {float(dt)!r}")
    cmd("thermo 0")
    mass = rho * 4.0 / 3.0 * np.pi * r**3
    weight = float(mass.sum()) * g

    def unbalanced() -> float:
        # LAMMPS's f holds gravity and the damping too: |F + m g| to within (1 ± α), the same
        # bound near rest as the others' criterion
        f = lmp.numpy.extract_atom("f")[:n, :2]
        return float(np.hypot(f[:, 0], f[:, 1]).sum()) / weight

    t0, c0 = time.perf_counter(), time.process_time()
    min_settle, max_settle = test["min_settle_steps"], test["max_settle_steps"]
    cmd(f"run {min_settle - min_settle % CHECK_STEPS}")
    steps = min_settle - min_settle % CHECK_STEPS
    unbal = unbalanced()
    while unbal >= BASE["settle_tolerance"] and steps < max_settle:
        cmd(f"run {CHECK_STEPS} pre no post no")
        steps += CHECK_STEPS
        unbal = unbalanced()
    t_settle = time.perf_counter() - t0
    # LAMMPS sorts its atoms in memory: take each atom's radius in the same order
    pos, rad = lmp.numpy.extract_atom("x")[:n, :2], lmp.numpy.extract_atom("radius")[:n]
    top = float((pos[:, 1] + rad).max())
    porosity = 1 - float(np.sum(np.pi * r * r)) / (L * top)
    v = test["platen_speed"]
    cmd(f"variable ptop equal {float(-v)!r}*(step-{steps})*{float(dt)!r}")
    cmd(f"region platen plane 0.0 {float(top)!r} 0.0 0.0 -1.0 0.0 move NULL v_ptop NULL units box")
    for k in range(LAMMPS_TYPES):
        kn = E * rk[k]
        cmd(
            f"fix top{k} c{k} wall/gran/region granular hooke {float(kn)!r} 0.0 tangential linear_history {float(kn / kr)!r} 0.0 {float(mu_w)!r} region platen contacts"
        )
    # fixes act in the order defined: the damping again after the platen, so that it damps the
    # whole force, platen contacts included, as in gelsweep and YADE
    cmd("unfix damp")
    cmd(f"fix damp all damping/cundall {float(BASE['local_damping'])!r} {float(BASE['local_damping'])!r}")
    terms = " ".join(f"f_top{k}[3]" for k in range(LAMMPS_TYPES))
    cmd(f"compute ptop all reduce sum {terms}")
    cmd("variable fplaten equal " + "+".join(f"c_ptop[{k + 1}]" for k in range(LAMMPS_TYPES)))
    record = Path(folder) / "lammps_platen.txt"
    # the platen force every RECORD_STEPS steps, written by LAMMPS itself: the test runs in
    # long chunks, so the Python between them costs nothing measurable
    cmd(
        f'fix rec all print {RECORD_STEPS} "$(step) ${{fplaten}}" file {record} screen no title "# step platen_force_on_particles_N"'
    )
    t1 = time.perf_counter()
    t_stress = 2 * BASE["radius"]
    load, chunk, first = 0, 2000, True
    while True:
        cmd(f"run {chunk}" + ("" if first else " pre no post no"))
        first = False
        load += chunk
        rows = np.loadtxt(record, ndmin=2)
        step = rows[:, 0] - steps
        h = top - v * step * dt
        # the plane's force on the particles is the sum of their contact forces from it
        s = -rows[:, 1] / (L * t_stress)
        seated = np.nonzero(s >= test["seating_stress"])[0]
        if len(seated):
            h0 = float(h[seated[0]])
            strain = (h0 - h[seated[0] :]) / h0
            if strain[-1] >= test["max_strain"]:
                last = int(np.argmax(strain >= test["max_strain"])) + 1
                strain, stress = strain[:last].tolist(), s[seated[0] :][:last].tolist()
                break
        elif load * v * dt > 0.5 * top:
            raise RuntimeError("LAMMPS: the platen never carried the seating stress")
    t_test = time.perf_counter() - t1
    cpu = time.process_time() - c0
    version = lmp.version()
    lmp.close()
    total = steps + load  # every step run, the last chunk's overshoot past max_strain included
    return {
        "particles": n,
        "types": LAMMPS_TYPES,
        "settle_steps": steps,
        "settle_unbalanced": unbal,
        "porosity": porosity,
        "top_m": top,
        "height_m": h0,
        "steps": total,
        "wall_s": t_settle + t_test,
        "particle_steps_per_s": n * total / (t_settle + t_test),
        "cpu_s": cpu,
        "particle_steps_per_cpu_s": n * total / cpu,
        "version": str(version),
        "strain": strain,
        "stress_Pa": stress,
    }


def window_mean(strain: np.ndarray, stress: np.ndarray, at: float) -> float:
    sel = np.abs(strain - at) <= WINDOW
    return float(stress[sel].mean()) if np.any(sel) else float("nan")


def curve_differences(ref: dict, other: dict) -> dict:
    """Relative differences of ``other``'s curve from ``ref``'s: modulus (0-0.1) and stresses."""
    from gelsweep.engine.scenarios.compression import fit_slope

    out = {}
    ea, sa = np.asarray(ref["strain"]), np.asarray(ref["stress_Pa"])
    eb, sb = np.asarray(other["strain"]), np.asarray(other["stress_Pa"])
    # both over their common strain range: a window at the end of one curve is one-sided
    top = min(ea.max(), eb.max())
    ea, sa, eb, sb = ea[ea <= top], sa[ea <= top], eb[eb <= top], sb[eb <= top]
    ma, mb = fit_slope(ea, sa, 0.1), fit_slope(eb, sb, 0.1)
    out["modulus_Pa"] = [ma, mb]
    out["modulus_rel_diff"] = (mb - ma) / ma
    for e in STRAINS:
        a, b = window_mean(ea, sa, e), window_mean(eb, sb, e)
        out[f"stress_at_{e:g}_Pa"] = [a, b]
        out[f"stress_at_{e:g}_rel_diff"] = (b - a) / a
    rel = [abs(v) for k, v in out.items() if k.endswith("rel_diff") and np.isfinite(v)]
    out["max_abs_rel_diff"] = max(rel) if rel else float("nan")
    out["agrees"] = bool(rel) and len(rel) == 1 + len(STRAINS) and max(rel) <= TOLERANCE
    return out


def compare(ref: dict, other: dict) -> dict:
    """``other`` against ``ref`` (gelsweep), each with strain from its own seating (the test as
    each code runs it), and under ``common_origin`` with ``other``'s strain counted from
    ``ref``'s seated height H0 instead: the stress against the platen's position.

    The seating moment is a threshold on a noisy force that only a few surface grains carry,
    and it moves each code's strain origin by its own fraction of a percent; the common
    origin takes that out and leaves the specimens' response."""
    out = curve_differences(ref, other)
    h = other["height_m"] * (1 - np.asarray(other["strain"]))
    rebased = {**other, "strain": ((ref["height_m"] - h) / ref["height_m"]).tolist()}
    out["common_origin"] = curve_differences(ref, rebased)
    out["seated_height_rel_diff"] = (other["height_m"] - ref["height_m"]) / ref["height_m"]
    return out


def dump_json(result: dict) -> str:
    """JSON with each list of numbers on one line, the curves' samples to 7 significant digits."""
    import re

    def short(obj):
        if isinstance(obj, dict):
            return {k: short(v) for k, v in obj.items()}
        if isinstance(obj, list):
            return [float(f"{v:.7g}") if isinstance(v, float) else short(v) for v in obj]
        return obj

    text = json.dumps(short(result), indent=1)
    return re.sub(
        r"\[\s*([-0-9.eE+,\s]+?)\s*\]", lambda m: "[" + ", ".join(x.strip() for x in m.group(1).split(",")) + "]", text
    )


def cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--particles", type=int, default=1000, help="spheres in the packing")
    ap.add_argument("--codes", default="gelsweep,yade", help="comma list of gelsweep, yade, lammps")
    ap.add_argument(
        "--inertial", type=float, default=5e-4, help="inertial number of the platen speed at the gravity stress [-]"
    )
    ap.add_argument(
        "--seating-factor",
        type=float,
        default=10.0,
        help="seating stress over the specimen's mean gravity stress (gelsweep's default seating stress) [-]",
    )
    ap.add_argument("--max-strain", type=float, default=0.1, help="strain at which the test stops [-]")
    ap.add_argument("--json", default=str(ROOT / "bench" / "results" / "peers_cpu.json"), help="output file")
    ap.add_argument(
        "--maker",
        default=None,
        choices=["yade", "gelsweep"],
        help="who makes the packing: yade (frictional, settled with the test's friction; the default where YADE is installed) or gelsweep (its frictionless genesis)",
    )
    ap.add_argument(
        "--packing",
        default=None,
        help="x,y,r CSV [m] of an earlier run (in its --keep folder, beside the box.json written there) instead of making one",
    )
    ap.add_argument("--keep", default=None, help="folder to keep the packing and the peers' files in")
    args = ap.parse_args(argv)
    codes = [c.strip() for c in args.codes.split(",") if c.strip()]
    folder = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="peers_"))
    folder.mkdir(parents=True, exist_ok=True)

    t0 = time.perf_counter()
    maker = args.maker or ("yade" if shutil.which("yade") or shutil.which("yadedaily") else "gelsweep")
    if args.packing:
        packing = Path(args.packing)
        box = json.loads((packing.parent / "box.json").read_text())
    elif maker == "yade":
        packing, box = make_packing_yade(args.particles, folder)
    else:
        packing, box = make_packing(args.particles, folder)
    (packing.parent / "box.json").write_text(json.dumps(box))
    test = test_setup(packing, box, args.inertial, args.max_strain, args.seating_factor)
    print(
        f"packing: {test['particles']} spheres, {box['width'] * 1e3:.2f} mm wide, top {test['packing_top_m'] * 1e3:.2f} mm, porosity {test['packing_porosity']:.4f} ({time.perf_counter() - t0:.0f} s)"
    )
    print(
        f"test: dt {test['dt']:.3e} s, platen {test['platen_speed'] * 1e3:.3f} mm/s, seating stress {test['seating_stress']:.1f} Pa ({args.seating_factor:g} × gravity stress; one grain alone would carry it at an overlap of {test['one_grain_seating_overlap']:.2f} r), to strain {args.max_strain:g}"
    )
    runs = {}
    runners = {
        "gelsweep": lambda: run_gelsweep(packing, box, test),
        "yade": lambda: run_yade(packing, box, test, folder),
    }
    if "lammps" in codes:
        runners["lammps"] = lambda: run_lammps(packing, box, test, folder)
    for code in ["gelsweep"] + [c for c in codes if c != "gelsweep"]:
        t = time.perf_counter()
        runs[code] = runners[code]()
        r = runs[code]
        print(
            f"{code}: {r['steps']} steps in {r['wall_s']:.1f} s ({r['cpu_s']:.1f} s CPU), {r['particle_steps_per_s']:.3e} particle-steps/s ({r['particle_steps_per_cpu_s']:.3e} per CPU-second); H0 {r['height_m'] * 1e3:.3f} mm ({time.perf_counter() - t:.0f} s with start-up)"
        )
    result = {
        "benchmark": "peers",
        "machine": {"cpu": cpu_name(), "cores": os.cpu_count(), "one_core_each": True},
        "base": BASE,
        "test": test,
        "box": box,
        "packing_maker": "given" if args.packing else maker,
        "tolerance": TOLERANCE,
        "runs": runs,
        "comparisons": {},
    }
    ok = True
    g = runs["gelsweep"]
    for code in runs:
        if code == "gelsweep":
            continue
        c = compare(g, runs[code])
        c["rate_ratio_gelsweep_over_peer"] = g["particle_steps_per_s"] / runs[code]["particle_steps_per_s"]
        c["cpu_rate_ratio_gelsweep_over_peer"] = g["particle_steps_per_cpu_s"] / runs[code]["particle_steps_per_cpu_s"]
        result["comparisons"][code] = c
        ok &= c["agrees"]
        print(
            f"gelsweep / {code}: rate ratio {c['rate_ratio_gelsweep_over_peer']:.2f} (per CPU-second {c['cpu_rate_ratio_gelsweep_over_peer']:.2f}); modulus {c['modulus_Pa'][0]:.4g} vs {c['modulus_Pa'][1]:.4g} Pa ({100 * c['modulus_rel_diff']:+.1f} %)"
        )
        for e in STRAINS:
            a, b = c[f"stress_at_{e:g}_Pa"]
            print(f"    stress at {e:g}: {a:.4g} vs {b:.4g} Pa ({100 * c[f'stress_at_{e:g}_rel_diff']:+.1f} %)")
        print(
            f"    largest difference {100 * c['max_abs_rel_diff']:.1f} % ({'within' if c['agrees'] else 'OUTSIDE'} {100 * TOLERANCE:.0f} %)"
        )
        co = c["common_origin"]
        print(
            f"    seated {100 * c['seated_height_rel_diff']:+.2f} % higher; from gelsweep's seated height: modulus {100 * co['modulus_rel_diff']:+.1f} %, stresses "
            + ", ".join(f"{100 * co[f'stress_at_{e:g}_rel_diff']:+.1f} %" for e in STRAINS)
            + f" (largest {100 * co['max_abs_rel_diff']:.1f} %)"
        )
    result["all_agree"] = bool(ok)
    path = Path(args.json)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(dump_json(result))
    print(f"wrote {path}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
