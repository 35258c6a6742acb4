"""Run an episode of the parallel env, recording video frames and the Fig. 4 style top-down plot."""

from __future__ import annotations

from pathlib import Path
from typing import Callable, Optional, Sequence

import numpy as np

from gym_uav_formation.envs.formation_tracking import FormationTrackingEnv
from gym_uav_formation.plotting import plot_topdown

Policy = Callable[[FormationTrackingEnv, dict], dict]


def run_episode(env: FormationTrackingEnv, policy: Policy, *, seed: Optional[int] = 0, video: Sequence[str | Path] = (),
                fps: Optional[float] = None, plot: Optional[str | Path] = None, frame_every: int = 1) -> dict:
    """Play one episode with ``policy(env, observations) -> actions``; return its episode metrics.

    ``observations`` holds the live agents only, so ``act``-style controllers can map it directly.

    ``video`` paths (``.mp4`` H.264 and/or ``.gif``) receive one ``rgb_array`` frame per env step
    (every ``frame_every`` steps), played at ``fps`` (default: real time, 1 / decision_period).
    ``plot`` receives the top-down trajectory PNG (obstacles, UAV paths coloured by time, target dashed).
    """
    if video and env.render_mode != "rgb_array":
        raise ValueError("recording video needs an env built with render_mode='rgb_array'")
    obs, _ = env.reset(seed=seed)
    recorders = []
    if video:
        from gym_uav_formation.render import VideoRecorder

        rate = fps if fps is not None else 1.0 / (env.decision_period * frame_every)
        recorders = [VideoRecorder(path, fps=rate) for path in video]
    try:
        step = 0
        while env.agents:
            if recorders and step % frame_every == 0:
                frame = env.render()
                for rec in recorders:
                    rec.append(frame)
            live = {a: obs[a] for a in env.agents}  # agents that just terminated left obs too
            obs, *_ = env.step(policy(env, live))
            step += 1
    finally:
        for rec in recorders:
            rec.close()
    if plot is not None:
        plot_episode(env, plot)
    return env.episode_metrics()


def plot_episode(env: FormationTrackingEnv, path: str | Path) -> Path:
    """Top-down PNG of the episode recorded so far, in the style of the paper's Fig. 4."""
    r = env._record
    n_obs = len(env.world.obstacles)
    return plot_topdown(path, env.world.obstacles, np.asarray(r["times"]), np.asarray(r["positions"]),
                        np.asarray(r["targets"]), area=env.world.field_config.area,
                        title=f"{env.num_uavs} UAVs, {n_obs} cylinders, {env.steps} steps")
