# Extrusion grid (seed chapter 5, Tables 5-12): needle inner diameter d × needle length L;
# mean contact force per region (entry, center, exit, substrate), the force-chain ratio
# μ_c per region, piston force and extruded mass versus time (series `extrusion`), and
# the binned contact-force field (series `force_field`) for contour plots.
# Particles r = 10 µm (SPEC erratum 9); piston at 1 mm/s; the geometry defaults the seed
# does not give (barrel width 1 mm, 45° cone, 0.3 mm stand-off) are scenario parameters.
# The ink is the scenario's default cohesive one (adhesion 150 Pa): it rests one fall time
# with the outlet open and the piston still (dripped_fraction_at_rest, below 1 % when it
# holds), then the piston pushes; ink_regime/ink_message flag an ink that drains or does
# not flow. docs/extrusion.md has a CPU-sized run of this grid and the flow curve.
# Expected: entry forces highest and falling with d; compare with the seed's PFC2D table
# in SPEC §8 (single runs, so expect scatter: use seeds).
# tests/api/test_example_specs.py validates it against the engine's `extrusion` scenario
# (an engine without that scenario answers 422 at `scenario`).
#   gelsweep submit examples/extrusion_grid.yaml --wait
name: extrusion grid
scenario: extrusion
base:
  radius: 1.0e-5           # [m]
  piston_speed: 1.0e-3     # [m/s]
sweep:
  nozzle_diameter: [2.0e-4, 3.0e-4, 4.0e-4, 5.0e-4]   # d [m]: 200, 300, 400, 500 µm
  needle_length: [2.5e-4, 5.0e-4, 1.0e-3]             # L [m]: 0.25, 0.5, 1.0 mm
combine: grid
seeds: 1
tags: [seed, extrusion]
