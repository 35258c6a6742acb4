"""Evaluate a saved policy (or a reference controller) on a scenario and print the metrics table.

    python examples/evaluate.py --policy policies/pretrained/mappo_paper_medium_n6.zip \\
        --scenario paper-medium --num-uavs 6 --dynamics pybullet --seeds 0-4 [--video out.mp4]

``--policy`` also accepts ``random`` and ``fly-at-target``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from gym_uav_formation.envs import FormationTrackingEnv
from gym_uav_formation.envs.recording import run_episode
from gym_uav_formation.metrics import aggregate
from policies.controllers import FlyAtTargetController, RandomController, load_policy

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
    ap.add_argument("--video", default="", help="record the first episode to this .mp4/.gif")
    ap.add_argument("--plot", default="", help="top-down PNG of the first episode")
    ap.add_argument("--json", default="", help="also write the aggregated metrics here")
    return ap.parse_args()


def make_controller(name: str):
    if name == "random":
        return RandomController(seed=0)
    if name == "fly-at-target":
        return FlyAtTargetController()
    return load_policy(name)


def parse_seeds(text: str) -> list[int]:
    if "-" in text:
        a, b = (int(v) for v in text.split("-"))
        return list(range(a, b + 1))
    return [int(v) for v in text.split(",")]


def evaluate(controller, scenario: str, num_uavs, dynamics: str, seeds: list[int], max_steps: int = 400,
             video: str = "", plot: str = "") -> dict:
    per_episode = []
    for i, seed in enumerate(seeds):
        env = FormationTrackingEnv(scenario, num_uavs=num_uavs, dynamics=dynamics, max_steps=max_steps,
                                   render_mode="rgb_array" if (video and i == 0) else None, render_size=(480, 360))
        controller.reset({"num_uavs": env.num_uavs})
        per_episode.append(run_episode(env, lambda e, obs: controller.act(obs), seed=seed,
                                       video=[video] if (video and i == 0) else (), plot=plot if (plot and i == 0) else None))
        env.close()
    return aggregate(per_episode)


def format_table(name: str, agg: dict) -> str:
    head = "| controller | " + " | ".join(COLUMNS) + " |\n|---|" + "---|" * len(COLUMNS)
    cells = " | ".join(f"{agg[c]['mean']:.3g} ± {agg[c]['std']:.2g}" for c in COLUMNS)
    return f"{head}\n| {name} | {cells} |"


def main(args: argparse.Namespace) -> dict:
    torch.set_num_threads(1)
    agg = evaluate(make_controller(args.policy), args.scenario, args.num_uavs, args.dynamics, parse_seeds(args.seeds),
                   args.max_steps, args.video, args.plot)
    print(format_table(Path(args.policy).stem, agg))
    if args.json:
        Path(args.json).write_text(json.dumps({k: agg[k] for k in COLUMNS}, indent=1))
    return agg


if __name__ == "__main__":
    main(parse())
