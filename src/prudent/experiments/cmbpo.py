"""`prudent reproduce cmbpo`: CMBPO against CPO, PPO-Lagrangian and TRPO-Lagrangian on HalfCheetahSafe,
AntSafe and AntCircle (CMBPO paper, Table I, Figures 2 and 3)."""

from __future__ import annotations

# Overrides per preset and method. `paper` keeps Table II; `cpu` keeps the method and shrinks
# its costliest parts, chosen by measurement (benchmarks/bench_cmbpo_epoch.py, docs/results/cmbpo.md).
PRESETS: dict[str, dict[str, list[str]]] = {
    "paper": {"cmbpo": []},
    "cpu": {
        "cmbpo": [
            "agent.batch_size=25000",
            "agent.dynamics.hidden=[200, 200]",
            "agent.policy_hidden=[64, 64]",
            "agent.value_hidden=[64, 64]",
        ]
    },
}
