"""Evaluate a controller over seeds: one fresh env and controller per episode, episodes in parallel processes.

Every episode is independent (its env is built from the config and reset with its seed, its
controller is built from the spec, and a torch network runs on one thread in a worker and in-process alike), so
the metrics do not depend on ``workers``.
"""

from __future__ import annotations

import dataclasses
import multiprocessing
import os
import sys
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Optional, Sequence

import numpy as np

from gym_uav_formation.controllers import checked_act, controller_env_kwargs, make_controller, resolve_spec
from gym_uav_formation.envs.scenarios import scenario_kwargs

__all__ = ["EvalConfig", "Job", "run_episode_job", "run_jobs", "evaluate", "validate_config"]


@dataclass
class EvalConfig:
    """One controller on one scenario over a list of seeds.

    Attributes:
        scenario: scenario preset (:data:`gym_uav_formation.envs.SCENARIOS`).
        controller: controller spec (:func:`gym_uav_formation.controllers.make_controller`).
        seeds: one episode per seed (the seed of ``env.reset``).
        num_uavs: number of UAVs; ``None``: the scenario's.
        dynamics: ``"pybullet"`` or ``"kinematic"``.
        max_steps: decisions per episode at most.
        workers: parallel processes; ``None``: ``min(os.cpu_count(), len(seeds))``; 1 runs in-process.
        env_kwargs: further :class:`~gym_uav_formation.envs.FormationTrackingEnv` keywords (e.g. ``sensing``).
        controller_kwargs: keywords for the controller's class or factory.
        label: name of the controller in tables and figures; default the spec.
    """

    scenario: str = "paper-medium"
    controller: str = "fly-at-target"
    seeds: Sequence[int] = (0,)
    num_uavs: Optional[int] = None
    dynamics: str = "pybullet"
    max_steps: int = 400
    workers: Optional[int] = None
    env_kwargs: dict = field(default_factory=dict)
    controller_kwargs: dict = field(default_factory=dict)
    label: str = ""

    def __post_init__(self) -> None:
        self.seeds = [int(s) for s in self.seeds]
        self.label = self.label or self.controller

    def resolved_workers(self, n_jobs: Optional[int] = None) -> int:
        n = len(self.seeds) if n_jobs is None else n_jobs
        return max(1, min(os.cpu_count() or 1, n) if self.workers is None else min(int(self.workers), max(n, 1)))

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


@dataclass
class Job:
    """One episode: a config, a seed and optional recordings."""

    config: EvalConfig
    seed: int
    video: Optional[str] = None
    plot: Optional[str] = None


def validate_config(config: EvalConfig) -> None:
    """Fail fast, in the calling process: unknown scenario or controller, bad numbers (``ValueError``)."""
    scenario_kwargs(config.scenario)
    resolve_spec(config.controller)
    if config.dynamics not in ("pybullet", "kinematic"):
        raise ValueError(f"dynamics must be 'pybullet' or 'kinematic', got {config.dynamics!r}")
    if not config.seeds:
        raise ValueError("at least one seed is needed")
    if config.max_steps < 1:
        raise ValueError(f"max_steps must be >= 1, got {config.max_steps}")
    if config.num_uavs is not None and config.num_uavs < 1:
        raise ValueError(f"num_uavs must be >= 1, got {config.num_uavs}")


def _make_env(config: EvalConfig, render: bool, controller_kwargs: Optional[dict] = None):
    from gym_uav_formation.envs import FormationTrackingEnv

    kw = {**(controller_kwargs or {}), **config.env_kwargs}  # the caller's keywords win
    if render:
        kw.setdefault("render_size", (480, 360))
    return FormationTrackingEnv(config.scenario, num_uavs=config.num_uavs, dynamics=config.dynamics,
                                max_steps=config.max_steps, render_mode="rgb_array" if render else None, **kw)


def _trajectory(env, per_decision: int = 4) -> dict:
    """The episode for figures, ``per_decision`` samples per decision: times, positions (T, N, 3), targets, obstacles."""
    r = env._record
    stride = max(1, env.ticks_per_step // per_decision)
    idx = np.arange(0, len(r["times"]), stride)
    return {"times": np.asarray(r["times"])[idx], "positions": np.asarray(r["positions"])[idx],
            "targets": np.asarray(r["targets"])[idx], "obstacles": np.asarray(env.world.obstacles.data),
            "area": tuple(float(v) for v in env.world.field_config.area)}


def run_episode_job(config: EvalConfig, seed: int, video: Optional[str] = None, plot: Optional[str] = None) -> dict:
    """Build the env and the controller, fly one episode with :func:`checked_act`, return its results.

    Returns ``{"scenario", "controller", "label", "seed", "num_uavs", "steps", "metrics", "trajectory",
    "env_kwargs"}``: ``metrics`` is :meth:`~gym_uav_formation.envs.FormationTrackingEnv.episode_metrics`,
    ``trajectory`` the arrays of :func:`_trajectory` (4 samples per decision, for figures), ``env_kwargs``
    the env keywords used beyond the config's fields (the controller's ``env_kwargs`` under the config's).
    """
    from gym_uav_formation.envs.recording import run_episode

    ctrl = make_controller(config.controller, **config.controller_kwargs)
    asked = controller_env_kwargs(ctrl)
    env = _make_env(config, render=bool(video), controller_kwargs=asked)
    torch = sys.modules.get("torch")
    threads = torch.get_num_threads() if torch is not None else None
    try:
        if torch is not None:  # one thread, in a worker or in-process: a network's sums differ with the thread count
            torch.set_num_threads(1)
        started = False

        def policy(e, obs: dict) -> dict:
            nonlocal started
            if not started:  # after env.reset(seed), before the first act
                ctrl.reset({"env": e, "num_uavs": e.num_uavs, "agents": list(e.agents), "scenario": config.scenario,
                            "seed": seed, "dynamics": config.dynamics})
                started = True
            return checked_act(ctrl, obs, e, name=config.label)

        metrics = run_episode(env, policy, seed=seed, video=[video] if video else (), plot=plot)
        return {"scenario": config.scenario, "controller": config.controller, "label": config.label, "seed": int(seed),
                "num_uavs": env.num_uavs, "steps": env.steps, "metrics": metrics, "trajectory": _trajectory(env),
                "env_kwargs": {**asked, **config.env_kwargs}}  # what the env was built with beyond the config's fields
    finally:
        env.close()
        if threads is not None:  # an in-process caller gets its own setting back
            torch.set_num_threads(threads)


def _run(job: Job) -> dict:
    return run_episode_job(job.config, job.seed, job.video, job.plot)


def _worker_init() -> None:
    os.environ.setdefault("OMP_NUM_THREADS", "1")


def _progress(total: int, desc: str, enabled: bool):
    try:
        from tqdm import tqdm
    except ImportError:  # a declared dependency; keep going without the bar
        return None
    return tqdm(total=total, desc=desc, unit="ep", disable=not enabled, file=sys.stderr)


def run_jobs(jobs: Iterable[Job], workers: int = 1, progress: bool = True, desc: str = "episodes") -> list[dict]:
    """Run episodes (in order of ``jobs`` in the result); ``workers > 1`` uses spawned processes."""
    jobs = list(jobs)
    for cfg in {id(j.config): j.config for j in jobs}.values():
        validate_config(cfg)
    bar = _progress(len(jobs), desc, progress)
    results: list[Optional[dict]] = [None] * len(jobs)
    try:
        if workers <= 1 or len(jobs) <= 1:
            for i, job in enumerate(jobs):
                results[i] = _run(job)
                if bar is not None:
                    bar.update(1)
        else:
            ctx = multiprocessing.get_context("spawn")
            with ProcessPoolExecutor(max_workers=min(workers, len(jobs)), mp_context=ctx, initializer=_worker_init) as pool:
                futures = {pool.submit(_run, job): i for i, job in enumerate(jobs)}
                try:
                    for fut in as_completed(futures):
                        results[futures[fut]] = fut.result()
                        if bar is not None:
                            bar.update(1)
                except BaseException:
                    pool.shutdown(wait=False, cancel_futures=True)  # do not wait for the queued episodes
                    raise
    finally:
        if bar is not None:
            bar.close()
    return results  # type: ignore[return-value]


def evaluate(config: EvalConfig, progress: bool = True, video: Optional[str | Path] = None,
             plot: Optional[str | Path] = None) -> list[dict]:
    """Run every seed of ``config``; results in seed order (see :func:`run_episode_job`).

    ``video`` (.mp4/.gif) and ``plot`` (top-down PNG) record the first seed's episode.
    """
    validate_config(config)
    jobs = [Job(config, s, str(video) if (video and i == 0) else None, str(plot) if (plot and i == 0) else None)
            for i, s in enumerate(config.seeds)]
    return run_jobs(jobs, config.resolved_workers(), progress, desc=f"{config.label} on {config.scenario}")
