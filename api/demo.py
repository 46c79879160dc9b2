"""The seed's COR sweep, sized for a CPU: the front page's one-click study."""

# The seed's specimen (r = 0.2 mm, 10 mm box, 35 % target porosity, E_c 3.9 kPa) cut to a
# 4 mm wide column: 192-200 discs settle 7.2-7.7 mm tall (18-19 diameters, porosity reached
# 0.17-0.18), trimmed flat by one diameter. The platen runs at the fastest speed whose inertial number at the seating stress
# is 8e-4, under the quasi-static bound 1e-3 (compression's `quasi_static`); moduli agreed
# within 4 % (per cor, 3 packings) with the same runs at 5e-4, so the rate does not show.
# Measured on a 2-core CPU, one engine process: the 15 cases as one batch in 42 s of CPU
# (36-63 thousand steps a case); modulus_Pa 1.50-2.20 kPa (means per cor 1.69-2.06 kPa,
# packing spread 25-300 Pa), modulus_1pct_Pa 1.28-2.11 kPa, inertial_number_max 8.0e-4 in
# every case, max_overlap 0.28-0.41.
DEMO_SPEC = {
    "name": "COR sweep (seed study, CPU-sized)",
    "scenario": "compression",
    "base": {"width": 4e-3, "height": 10e-3, "trim": 4e-4, "max_inertial_number": 8e-4},
    "sweep": {"cor": [0.2, 0.4, 0.6, 0.8, 1.0]},
    "combine": "grid",
    "seeds": 3,
    "tags": ["demo", "cor-sweep"],
}
DEMO_SUMMARY = (
    "5 restitutions × 3 random packings: about 200 discs of the seed's size in a 4 mm × 10 mm box "
    "(a specimen about 19 grains tall), the platen as fast as stays quasi-static (inertial number 8·10⁻⁴) — "
    "about a minute on a CPU"
)
