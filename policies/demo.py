"""The shipped policy's demo: one paper-medium episode in full physics, its metrics table, an MP4 and the
top-down trajectory PNG.

It reaches the ``uav-formation`` command line as the ``policy-demo`` subcommand, through the
``gym_uav_formation.commands`` entry-point group (``setup.cfg``); ``uav-formation demo`` runs it
first when it is installed.
"""

from __future__ import annotations

import argparse
from pathlib import Path


def run_policy_demo(out: str = "outputs", seed: int = 0, scenario: str = "paper-medium", dynamics: str = "pybullet",
                    max_steps: int = 400, verbose: bool = True) -> dict:
    import torch

    from gym_uav_formation.envs import FormationTrackingEnv
    from gym_uav_formation.envs.recording import run_episode
    from policies.controllers import load_pretrained

    torch.set_num_threads(1)
    controller = load_pretrained()
    env = FormationTrackingEnv(scenario, dynamics=dynamics, max_steps=max_steps, render_mode="rgb_array", render_size=(480, 360),
                               **controller.env_kwargs)  # the env settings the policy flies with
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    controller.reset({"env": env})

    def policy(e, obs: dict) -> dict:
        return controller.act(obs)

    metrics = run_episode(env, policy, seed=seed, video=[folder / "policy_episode.mp4"],
                          plot=folder / "policy_episode_topdown.png")
    env.close()
    if verbose:
        keys = ("tracking_error_m", "collision_rate_pct", "min_obstacle_distance_m", "min_uav_distance_m",
                "formation_error_pct", "path_length_m", "duration_s", "alive_pct")
        print("| " + " | ".join(keys) + " |\n|" + "---|" * len(keys))
        print("| " + " | ".join(f"{metrics[k]:.3g}" for k in keys) + " |")
        print(f"pretrained MAPPO on {scenario} ({dynamics}), seed {seed}: wrote {folder}/policy_episode.mp4 and "
              f"{folder}/policy_episode_topdown.png")
    return metrics


def pretrained_available() -> bool:
    from policies.controllers import PRETRAINED

    return PRETRAINED.is_file()


def _run(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    if not pretrained_available():
        parser.error("the shipped checkpoint is missing from policies/pretrained/")
    run_policy_demo(out=args.out, seed=args.seed, scenario=args.scenario, dynamics=args.dynamics, max_steps=args.max_steps)
    return 0


def add_command(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Adds ``policy-demo`` to the ``uav-formation`` subcommands (the ``gym_uav_formation.commands`` hook)."""
    p = sub.add_parser("policy-demo", help="fly the shipped MAPPO policy for one episode (video, top-down plot, metrics)")
    p.add_argument("--out", default="outputs")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--scenario", default="paper-medium")
    p.add_argument("--dynamics", default="pybullet", choices=("pybullet", "kinematic"))
    p.add_argument("--max-steps", type=int, default=400)
    p.set_defaults(func=_run)
    return p
