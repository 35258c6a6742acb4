"""Evaluate a saved policy (or any controller) on a scenario and print the metrics table.

    python examples/evaluate.py --policy policies/pretrained/mappo_paper_medium_n6.zip \\
        --scenario paper-medium --num-uavs 6 --dynamics pybullet --seeds 0-4 [--video out.mp4]

``--policy`` takes any controller spec of :func:`gym_uav_formation.controllers.make_controller`:
a MAPPO ``.zip``, a name (``random``, ``fly-at-target``, ``iapf``, ``vrb``, ``leader``, ``mappo``)
or ``module:attr``. A thin wrapper over :mod:`gym_uav_formation.harness` (``uav-formation eval``
is the full command: tables, provenance, parallel workers).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from gym_uav_formation.harness import EvalConfig, evaluate, summarize
from gym_uav_formation.harness.commands import parse_seeds

COLUMNS = ("tracking_error_m", "collision_rate_pct", "min_obstacle_distance_m", "min_uav_distance_m", "formation_error_pct",
           "path_length_m")


def parse() -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--policy", default="policies/pretrained/mappo_paper_medium_n6.zip")
    ap.add_argument("--scenario", default="paper-medium")
    ap.add_argument("--num-uavs", type=int, default=None)
    ap.add_argument("--dynamics", default="pybullet", choices=("pybullet", "kinematic"))
    ap.add_argument("--seeds", default="0-4", help="a range a-b or a comma list")
    ap.add_argument("--max-steps", type=int, default=400)
    ap.add_argument("--workers", type=int, default=None, help="parallel processes (default: min(cores, seeds))")
    ap.add_argument("--video", default="", help="record the first episode to this .mp4/.gif")
    ap.add_argument("--plot", default="", help="top-down PNG of the first episode")
    ap.add_argument("--json", default="", help="also write the aggregated metrics here")
    return ap.parse_args()


def format_table(name: str, agg: dict) -> str:
    head = "| controller | " + " | ".join(COLUMNS) + " |\n|---|" + "---|" * len(COLUMNS)
    cells = " | ".join(f"{agg[c]['mean']:.3g} ± {agg[c]['std']:.2g}" for c in COLUMNS)
    return f"{head}\n| {name} | {cells} |"


def main(args: argparse.Namespace) -> dict:
    config = EvalConfig(scenario=args.scenario, controller=args.policy, seeds=parse_seeds(args.seeds), num_uavs=args.num_uavs,
                        dynamics=args.dynamics, max_steps=args.max_steps, workers=args.workers)
    agg = summarize(evaluate(config, video=args.video or None, plot=args.plot or None))
    print(format_table(Path(args.policy).stem, agg))
    if args.json:
        Path(args.json).write_text(json.dumps({k: agg[k] for k in COLUMNS}, indent=1))
    return agg


if __name__ == "__main__":
    main(parse())
