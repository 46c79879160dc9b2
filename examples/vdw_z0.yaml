# The seed's z0 finding (§2.7, figure 12; SPEC §4, §7): a column of ~92 grains of
# r = 0.2 mm released onto a floor, with van der Waals attraction (A = 1e-19 J) at a cut-off
# distance z0 of 0.5 or 1.0 nm, under each of the two laws (docs/van-der-waals.md).
# The grains are a monolayer of spheres (mass_model sphere, thickness = one diameter), so
# vdW matters: the Bond number F_vdw(z0)/(m g), reported as bond_number, is 17.8 at 0.5 nm
# and 4.45 at 1.0 nm (discs of t = 1 m: 5e-3, no effect).
# Expected: vdw_law cutoff (the attraction held at A R_eq/(6 z0²) in contact too): 0.5 nm
# clumps (the column stands: runout_m about half the column width, no repose angle) and
# 1.0 nm flows into a heap of about 20-30°. vdw_law seed (the thesis's law, no attraction
# in overlap): resting contacts overlap, so neither z0 clumps; both collapse like dry grains
# (their flowing heaps stand a little higher than dry ones: docs/van-der-waals.md).
# Size: 8 cases × 92 grains. The seed law's ramp below z0 sets its time step (3e-7 s at
# 0.5 nm against 5e-6 s for cutoff): a GPU minute; on a CPU the cutoff cases take seconds,
# the seed-law ones a few minutes each.
#   gelsweep submit examples/vdw_z0.yaml --wait
name: vdW z0 finding
scenario: repose
base:
  column_width: 3.0e-3     # [m]
  column_height: 6.0e-3    # [m], box the column is made in (it settles to ~4.9 mm)
  floor_width: 30.0e-3     # [m]
  max_time: 0.6            # [s]
  radius: 0.2e-3           # [m]
  mass_model: sphere
  thickness: 0.4e-3        # [m], one diameter: k_n = E_c·R, as for a monolayer of spheres
  vdw: true
  hamaker: 1.0e-19         # [J]
sweep:
  vdw_law: [seed, cutoff]
  z0: [0.5e-9, 1.0e-9]     # [m]
combine: grid
seeds: 2
tags: [seed, vdw, repose]
