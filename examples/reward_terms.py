"""Typical size of each weighted reward term per decision, for one controller (the reward-scale check).

    python examples/reward_terms.py --controller iapf --scenario paper-medium --seeds 100-102

Prints, per reward term (eq. 8's four and the optional size term ``r_z``, 0 unless ``--lambda-z``),
the first decision's value and the median, mean and 10th percentile (the costly tail) over the later decisions, averaged over the live agents. With the paper's
weights no term should swamp the others for a controller that tracks well, and the first,
rest-to-rest decision should not be an outlier.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np
from _config import config_parser

from gym_uav_formation.controllers import controller_env_kwargs, make_controller
from gym_uav_formation.envs import FormationTrackingEnv
from gym_uav_formation.harness.commands import parse_seeds
from gym_uav_formation.rewards import TERMS, RewardConfig


@dataclass
class Config:
    controller: str = "iapf"
    scenario: str = "paper-medium"
    dynamics: str = "kinematic"
    seeds: str = "100-102"
    lambda_s: float = 0.1  # the paper's weight
    snap_scale: float = 100.0  # RewardConfig's default (m/s^4); 1 = the paper's raw snap
    lambda_z: float = 0.0  # the formation-size weight (RewardConfig.lambda_z; not in the paper, so 0)


def make_env(cfg: Config, controller_kwargs: Optional[dict] = None) -> FormationTrackingEnv:
    """The env, with the keywords the controller flies with (``controller_env_kwargs``)."""
    return FormationTrackingEnv(cfg.scenario, dynamics=cfg.dynamics, sensing="analytic",
                                reward=RewardConfig(lambda_s=cfg.lambda_s, snap_scale=cfg.snap_scale,
                                                    lambda_z=cfg.lambda_z), **(controller_kwargs or {}))


def episode_terms(cfg: Config, seed: int) -> np.ndarray:
    """(decisions, len(TERMS)) weighted terms, mean over the live agents."""
    ctrl = make_controller(cfg.controller)
    env = make_env(cfg, controller_env_kwargs(ctrl))
    obs, _ = env.reset(seed=seed)
    ctrl.reset({"env": env, "num_uavs": env.num_uavs, "agents": list(env.agents), "seed": seed})
    rows = []
    while env.agents:
        obs, _, _, _, infos = env.step(ctrl.act({a: obs[a] for a in env.agents}))
        rows.append([np.mean([i["reward_terms"][k] for i in infos.values()]) for k in TERMS])
    env.close()
    return np.asarray(rows)


def main(cfg: Config) -> dict:
    per_seed = [episode_terms(cfg, s) for s in parse_seeds(cfg.seeds)]
    first = np.mean([t[0] for t in per_seed], axis=0)
    later = np.concatenate([t[1:] for t in per_seed])
    out = {}
    print(f"{cfg.controller} on {cfg.scenario} ({cfg.dynamics}), seeds {cfg.seeds}, lambda_s {cfg.lambda_s}, "
          f"snap_scale {cfg.snap_scale} m/s^4, lambda_z {cfg.lambda_z}; weighted terms per decision")
    print("| term | first decision | median | mean | 10th percentile |\n|---|---:|---:|---:|---:|")
    for j, k in enumerate(TERMS):
        out[k] = dict(first=first[j], median=np.median(later[:, j]), mean=later[:, j].mean(),
                      p10=np.percentile(later[:, j], 10))
        print(f"| {k} | {first[j]:.3g} | {out[k]['median']:.3g} | {out[k]['mean']:.3g} | {out[k]['p10']:.3g} |")
    return out


if __name__ == "__main__":
    main(Config(**vars(config_parser(Config, __doc__.splitlines()[0]).parse_args())))
