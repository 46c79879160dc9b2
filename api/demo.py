"""The seed's COR sweep, sized for a CPU: the front page's one-click study."""

DEMO_SPEC = {
    "name": "COR sweep (seed study, CPU-sized)",
    "scenario": "compression",
    # 150 particles and a 10 mm/s platen (the seed's is 0.1 mm/s): the five cases run as one
    # batch in about 12 s on one CPU core once Warp's kernels are compiled
    "base": {"particles": 150, "platen_speed": 1e-2, "strain_increment": 5e-3},
    "sweep": {"cor": [0.2, 0.4, 0.6, 0.8, 1.0]},
    "combine": "grid",
    "seeds": 1,
    "tags": ["demo", "cor-sweep"],
}
