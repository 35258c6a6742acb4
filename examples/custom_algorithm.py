"""Bring your own algorithm: train it on the plain PettingZoo API, wrap it as a controller, evaluate it.

    python examples/custom_algorithm.py --budget 64            # train (~10 s), evaluate, write a table
    uav-formation eval --controller examples.custom_algorithm:MyController --scenario paper-low \\
        --dynamics kinematic --seeds 0-4                       # the same controller from the CLI (repo root)

The method is deliberately tiny and needs no torch: a 7-parameter linear steering law over three
hand features of each UAV's own observation (``obs["self"]``, heading frame: the target offset
``p_i0 = [3:6]``, the velocity relative to the target ``v_i0 = [6:9]`` and the formation gradient
``grad f_i = [9:12]``), improved by the cross-entropy method (CEM) on the env's team reward.

Walk-through, top to bottom:

1. :class:`Config` and :func:`make_env`: every setting and the env factory, in plain sight;
2. :class:`LinearSteering`: the policy (parameters -> actions for all live agents);
3. :func:`episode_return` and :func:`train_cem`: the training loop, plain ``env.reset`` / ``env.step``;
4. :class:`MyController`: the controller protocol (``reset(env_info)``, ``act(observations)``);
5. :func:`main`: train, save the parameters, evaluate through :mod:`gym_uav_formation.harness`.

To make ``MyController`` a named controller of an installed package, declare an entry point in
the group ``gym_uav_formation.controllers``; ``uav-formation eval --controller linear-cem`` and
``uav-formation list-controllers`` then find it::

    # pyproject.toml of your package
    [project.entry-points."gym_uav_formation.controllers"]
    linear-cem = "my_package.custom_algorithm:MyController"

    # or setup.cfg
    [options.entry_points]
    gym_uav_formation.controllers =
        linear-cem = my_package.custom_algorithm:MyController
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Optional

import numpy as np

from gym_uav_formation.envs import FormationTrackingEnv
from gym_uav_formation.planning import PrimitiveLibrary, RefinementBounds

PARAMS_FILE = Path("outputs/custom_algorithm/params.json")  # where main() saves, and MyController looks (cwd-relative)
# [target gain, damping, formation gain, distance slope, distance offset, target-velocity gain, catch-up gain]
DEFAULT_PARAMS = np.array([1.0, 0.5, 1.0, 0.5, 1.0, 1.0, 0.3])


# ---------------------------------------------------------------------- 1. settings and the env factory
@dataclass
class Config:
    scenario: str = "paper-low"
    num_uavs: int = 4
    obstacles: str = "none"  # the steering law knows nothing about obstacles
    dynamics: str = "kinematic"
    max_steps: int = 30  # decisions per training episode (0.5 s each)
    budget: int = 64  # training episodes in total
    population: int = 8  # CEM candidates per iteration
    elite_frac: float = 0.25
    init_std: float = 0.5
    seed: int = 0
    eval_seeds: str = "100-104"
    eval_max_steps: int = 60
    workers: int = 0  # 0: min(cores, seeds)
    out: str = str(PARAMS_FILE.parent)


def parse() -> Config:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    for name, value in asdict(Config()).items():
        ap.add_argument("--" + name.replace("_", "-"), type=type(value), default=value)
    return Config(**vars(ap.parse_args()))


def make_env(cfg: Config, max_steps: Optional[int] = None) -> FormationTrackingEnv:
    """The training env: a plain PettingZoo ParallelEnv (kinematic, no voxel sensing: fast)."""
    return FormationTrackingEnv(cfg.scenario, num_uavs=cfg.num_uavs, obstacles=cfg.obstacles, dynamics=cfg.dynamics,
                                max_steps=max_steps or cfg.max_steps, sensing=None)


# ---------------------------------------------------------------------- 2. the policy
class LinearSteering:
    """Steer along ``d = k_t p_i0 - k_d v_i0 - k_f grad f_i``; pick the primitive nearest ``d`` and refine it."""

    def __init__(self, params: np.ndarray, library: Optional[PrimitiveLibrary] = None) -> None:
        self.params = np.asarray(params, dtype=float)
        self.library = library or PrimitiveLibrary()
        self.bounds = RefinementBounds.from_params(library=self.library)
        self.elev, self.azim = self.library.angles(np.arange(self.library.n_primitives))

    def act(self, observations: dict) -> dict:
        k_t, k_d, k_f, d_slope, d_off, k_v, k_c = self.params
        out = {}
        for agent, obs in observations.items():
            s = obs["self"].astype(float)
            v, p_target, v_rel, grad = s[0:3], s[3:6], s[6:9], s[9:12]
            d = k_t * p_target - k_d * v_rel - k_f * grad
            az = np.arctan2(d[1], d[0])
            el = np.arctan2(d[2], np.hypot(d[0], d[1]))
            k = int(np.argmin(np.abs(self.azim - az) / self.bounds.delta_phi + np.abs(self.elev - el) / self.bounds.delta_theta))
            refine = np.zeros(9, np.float32)
            refine[0] = np.tanh(d_slope * np.linalg.norm(d) - d_off)
            refine[1] = np.clip((el - self.elev[k]) / self.bounds.delta_theta, -1, 1)
            refine[2] = np.clip((az - self.azim[k]) / self.bounds.delta_phi, -1, 1)
            v_goal = k_v * (v - v_rel) + k_c * p_target  # the target's velocity plus a catch-up term
            refine[3:6] = np.clip(v_goal / self.bounds.max_speed, -1, 1)
            out[agent] = {"primitive": k, "refine": refine}
        return out


# ---------------------------------------------------------------------- 3. training: CEM on the plain PettingZoo loop
def episode_return(env: FormationTrackingEnv, policy: LinearSteering, seed: int) -> float:
    """Sum over decisions of the mean reward of the live UAVs (the env's eq. 8 team reward)."""
    obs, _ = env.reset(seed=seed)
    total = 0.0
    while env.agents:
        obs, rewards, terminations, truncations, infos = env.step(policy.act({a: obs[a] for a in env.agents}))
        total += float(np.mean(list(rewards.values())))
    return total


def train_cem(cfg: Config, verbose: bool = True) -> tuple[np.ndarray, list[dict]]:
    """Cross-entropy method: sample candidates around the mean, refit mean and std to the elite.

    All candidates of one iteration fly the same seed (common random numbers), so they are ranked
    on the same obstacle field and start.
    """
    rng = np.random.default_rng(cfg.seed)
    env = make_env(cfg)
    mean, std = DEFAULT_PARAMS.copy(), np.full(DEFAULT_PARAMS.shape, cfg.init_std)
    n_elite = max(1, int(round(cfg.elite_frac * cfg.population)))
    history = []
    iterations = max(1, cfg.budget // cfg.population)
    for it in range(iterations):
        candidates = mean + std * rng.standard_normal((cfg.population, mean.size))
        candidates[0] = mean  # keep the current mean in the race
        seed = cfg.seed * 1000 + it
        scores = np.array([episode_return(env, LinearSteering(c), seed) for c in candidates])
        elite = candidates[np.argsort(scores)[-n_elite:]]
        mean, std = elite.mean(axis=0), np.maximum(elite.std(axis=0), 0.05)
        history.append({"iteration": it, "mean_score": float(scores.mean()), "best_score": float(scores.max()),
                        "mean_candidate_score": float(scores[0])})
        if verbose:
            print(f"CEM iteration {it + 1}/{iterations}: best return {scores.max():8.1f}, "
                  f"population mean {scores.mean():8.1f}", flush=True)
    env.close()
    return mean, history


# ---------------------------------------------------------------------- 4. the controller protocol
class MyController:
    """The trained steering law behind ``reset(env_info)`` / ``act(observations)``.

    Args:
        params: the 7 parameters; default: read from ``params_path``.
        params_path: a JSON saved by :func:`main` (default ``outputs/custom_algorithm/params.json``,
            relative to the working directory); :data:`DEFAULT_PARAMS` when the file is missing.
    """

    name = "linear-cem"

    def __init__(self, params: Optional[list] = None, params_path: Optional[str] = None) -> None:
        path = Path(params_path) if params_path else PARAMS_FILE
        if params is None:
            params = json.loads(path.read_text())["params"] if path.is_file() else DEFAULT_PARAMS
        self.policy = LinearSteering(np.asarray(params, dtype=float))

    def reset(self, env_info: dict) -> None:
        pass  # stateless; env_info["env"] would give privileged state if the method wanted it

    def act(self, observations: dict) -> dict:
        return self.policy.act(observations)


# ---------------------------------------------------------------------- 5. train, save, evaluate with the harness
SPEC = "examples.custom_algorithm:MyController"


def main(cfg: Config) -> dict:
    from gym_uav_formation.harness import EvalConfig, evaluate, table_rows, write_table
    from gym_uav_formation.harness.commands import parse_seeds
    from gym_uav_formation.harness.tables import markdown_table

    # The harness builds controllers from a spec string, in worker processes too; make this file
    # importable as examples.custom_algorithm wherever the script is started from (an installed
    # package, registered through an entry point, would not need this line).
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

    t0 = time.perf_counter()
    params, history = train_cem(cfg)
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    params_path = out / "params.json"
    params_path.write_text(json.dumps({"params": params.tolist(), "history": history, "config": asdict(cfg)}, indent=1))
    print(f"trained in {time.perf_counter() - t0:.1f} s; parameters in {params_path}")

    seeds = parse_seeds(cfg.eval_seeds)
    common = dict(scenario=cfg.scenario, seeds=seeds, num_uavs=cfg.num_uavs, dynamics=cfg.dynamics,
                  max_steps=cfg.eval_max_steps, workers=cfg.workers or None,
                  env_kwargs={"obstacles": cfg.obstacles, "sensing": None})
    configs = [EvalConfig(controller=SPEC, controller_kwargs={"params": DEFAULT_PARAMS.tolist()}, label="linear (untrained)",
                          **common),
               EvalConfig(controller=SPEC, controller_kwargs={"params_path": str(params_path)}, label="linear-cem", **common),
               EvalConfig(controller="fly-at-target", **common)]
    results = {c.label: evaluate(c, progress=False) for c in configs}
    rows = table_rows(results)
    print(markdown_table(rows))
    files = write_table(out / "table", {cfg.scenario: rows}, configs, title="custom algorithm vs references")
    print(f"wrote {files['markdown']}, {files['csv']} and {files['provenance']}")
    print(f"from the CLI (repo root): uav-formation eval --controller {SPEC} --scenario {cfg.scenario} "
          f"--num-uavs {cfg.num_uavs} --dynamics {cfg.dynamics} --sensing none")
    return {"params": params, "history": history, "rows": rows, "files": files}


if __name__ == "__main__":
    main(parse())
