"""The seed's COR sweep, sized for a CPU: the front page's one-click study."""

DEMO_SPEC = {
    "name": "COR sweep (seed study, CPU-sized)",
    "scenario": "compression",
    # few particles and a fast platen so five cases finish in about a minute on two cores
    "base": {"particles": 150},
    "sweep": {"cor": [0.2, 0.4, 0.6, 0.8, 1.0]},
    "combine": "grid",
    "seeds": 1,
    "tags": ["demo", "cor-sweep"],
}
