"""Named scenario presets. Every value is an environment keyword and any keyword overrides it.

=================  ======  ==========  ===========================  ===============================
name               UAVs    cylinders   formation                    target
=================  ======  ==========  ===========================  ===============================
paper-low          6       50          circle                       sinusoid along +x (Table I)
paper-medium       6       75          circle                       sinusoid along +x (Table I)
paper-high         6       100         circle                       sinusoid along +x (Table I)
switching          4       50          square, arrow at 20 s,       sinusoid (Fig. 6)
                                       line at 40 s
letters            12      50          the word "ICRA"              sinusoid (Fig. 1); 18 UAVs work
                                                                    too (``num_uavs=18``)
cross-scale        any     75          circle                       sinusoid (Table III: N = 4, 8,
                                                                    12, 16)
=================  ======  ==========  ===========================  ===============================
"""

from __future__ import annotations

from typing import Any

SCENARIOS: dict[str, dict[str, Any]] = {
    "paper-low": {"num_uavs": 6, "obstacles": "low", "formation": "circle", "target": "sinusoid"},
    "paper-medium": {"num_uavs": 6, "obstacles": "medium", "formation": "circle", "target": "sinusoid"},
    "paper-high": {"num_uavs": 6, "obstacles": "high", "formation": "circle", "target": "sinusoid"},
    "switching": {"num_uavs": 4, "obstacles": "low", "formation": [(0.0, "square"), (20.0, "arrow"), (40.0, "line_horizontal")],
                  "target": "sinusoid"},
    "letters": {"num_uavs": 12, "obstacles": "low", "formation": "word:ICRA", "target": "sinusoid", "max_agents": 18},
    "cross-scale": {"num_uavs": 8, "obstacles": "medium", "formation": "circle", "target": "sinusoid"},
}


def scenario_kwargs(name: str) -> dict[str, Any]:
    if name not in SCENARIOS:
        raise ValueError(f"unknown scenario {name!r}; choose one of {sorted(SCENARIOS)}")
    return dict(SCENARIOS[name])
