"""``make demo`` with the shipped policy: one paper-medium episode in full physics, its metrics
table, an MP4 and the top-down trajectory PNG. Needs the ``train`` extra (torch)."""

from __future__ import annotations

from pathlib import Path


def run_policy_demo(out: str = "outputs", seed: int = 0, scenario: str = "paper-medium", dynamics: str = "pybullet",
                    max_steps: int = 400, verbose: bool = True) -> dict:
    import torch

    from gym_uav_formation.envs import FormationTrackingEnv
    from gym_uav_formation.envs.recording import run_episode
    from policies.controllers import load_pretrained

    torch.set_num_threads(1)
    controller = load_pretrained()
    env = FormationTrackingEnv(scenario, dynamics=dynamics, max_steps=max_steps, render_mode="rgb_array", render_size=(480, 360))
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    metrics = run_episode(env, lambda e, obs: controller.act(obs), seed=seed, video=[folder / "policy_episode.mp4"],
                          plot=folder / "policy_episode_topdown.png")
    env.close()
    if verbose:
        keys = ("tracking_error_m", "collision_rate_pct", "min_obstacle_distance_m", "min_uav_distance_m",
                "formation_error_pct", "path_length_m", "duration_s", "alive_pct")
        print("| " + " | ".join(keys) + " |\n|" + "---|" * len(keys))
        print("| " + " | ".join(f"{metrics[k]:.3g}" for k in keys) + " |")
        print(f"pretrained MAPPO (with its collision shield) on {scenario} ({dynamics}), seed {seed}: wrote {folder}/policy_episode.mp4 and "
              f"{folder}/policy_episode_topdown.png")
    return metrics


def pretrained_available() -> bool:
    try:
        import torch  # noqa: F401

        from policies.controllers import PRETRAINED
    except ImportError:
        return False
    return PRETRAINED.is_file()
