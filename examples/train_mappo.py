"""Train the graph MAPPO policy on FormationTracking-v0.

    python examples/train_mappo.py --scenario paper-medium --num-uavs 6 --dynamics kinematic \\
        --timesteps 500000 --n-envs 2 --seed 0 --out runs/mappo

Every run writes <out>/checkpoints/*.zip, <out>/progress.csv (SB3's CSV logger), <out>/final.zip
and <out>/training_curve.png. ``--resume <zip>`` continues from a checkpoint.
"""

from __future__ import annotations

import csv
import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import torch
from _config import config_parser
from _curves import line_plot
from stable_baselines3.common.callbacks import CheckpointCallback
from stable_baselines3.common.logger import configure

from gym_uav_formation.rewards import RewardConfig
from policies.mappo import MAPPO
from policies.vec_env import make_formation_vec_env


@dataclass
class Config:
    scenario: str = "paper-medium"
    num_uavs: int = 6
    dynamics: str = "kinematic"
    timesteps: int = 500_000  # agent-steps
    n_envs: int = 2  # environment copies, each in its own subprocess when > 1
    n_steps: int = 128  # rollout length per slot
    batch_size: int = 256
    # "--n-epochs 5 --voxel-preset light" is 2x faster but did not show learning parity (3 old seeds, 2 new)
    # (BENCHMARKS.md, "Training throughput"), so the defaults keep the paper encoder and 10 epochs
    n_epochs: int = 10
    voxel_preset: str = "paper"  # policies.features.VOXEL_PRESETS: "paper" or "light"
    learner_threads: int = 2  # torch threads for PPO updates (the env subprocesses idle meanwhile); 0 = torch_threads
    learning_rate: float = 3e-4
    seed: int = 0
    out: str = "runs/mappo"
    resume: str = ""
    checkpoint_every: int = 50_000  # agent-steps
    torch_threads: int = 1
    lambda_s: float = 0.1  # the paper's smoothness weight, on the snap in units of RewardConfig.snap_scale (100 m/s^4)
    ent_coef: float = 0.01
    # kinematic bodies pass through cylinders, full physics flips the Crazyflie on any touch: with
    # collision_terminates the kinematic env ends a UAV at its first contact, as pybullet does
    collision_terminates: bool = False
    collision_penalty: float = 10.0
    crash_penalty: float = 50.0


def parse() -> Config:
    ap = config_parser(Config, __doc__.splitlines()[0])
    return Config(**vars(ap.parse_args()))


def make_env(cfg: Config):
    return make_formation_vec_env(cfg.n_envs, subprocess=cfg.n_envs > 1, seed=cfg.seed, scenario=cfg.scenario,
                                  num_uavs=cfg.num_uavs, dynamics=cfg.dynamics, reward=RewardConfig(lambda_s=cfg.lambda_s),
                                  collision_terminates=cfg.collision_terminates, collision_penalty=cfg.collision_penalty,
                                  crash_penalty=cfg.crash_penalty)


def plot_curve(progress_csv: Path, out_png: Path) -> None:
    """Mean episode return per agent against agent-steps, from SB3's CSV log."""
    rows = list(csv.DictReader(progress_csv.open()))
    pts = [(float(r["time/total_timesteps"]), float(r["rollout/ep_rew_mean"])) for r in rows
           if r.get("rollout/ep_rew_mean") not in (None, "")]
    x, y = (list(v) for v in zip(*pts)) if pts else ([], [])
    line_plot(x, y, "mean episode return per agent vs agent-steps", out_png)


def main(cfg: Config) -> Path:
    torch.set_num_threads(cfg.torch_threads)
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.json").write_text(json.dumps(asdict(cfg), indent=1))
    env = make_env(cfg)
    hyper = dict(n_steps=cfg.n_steps, batch_size=cfg.batch_size, n_epochs=cfg.n_epochs, learning_rate=cfg.learning_rate,
                 ent_coef=cfg.ent_coef, seed=cfg.seed, learner_threads=cfg.learner_threads or None)
    if cfg.resume:  # the command line, not the checkpoint, sets the hyperparameters of the continued run;
        # the architecture (voxel preset included) is the checkpoint's
        model = MAPPO.load(cfg.resume, env=env, device="cpu", **hyper)
    else:
        policy_kwargs = dict(features_extractor_kwargs=dict(voxel_preset=cfg.voxel_preset))
        model = MAPPO(env, device="cpu", verbose=1, policy_kwargs=policy_kwargs, **hyper)
    model.set_logger(configure(str(out), ["stdout", "csv"]))
    every = max(1, cfg.checkpoint_every // env.num_envs)
    t0 = time.time()
    model.learn(cfg.timesteps, callback=CheckpointCallback(every, str(out / "checkpoints"), name_prefix="mappo"),
                reset_num_timesteps=True)
    model.save(out / "final.zip")
    plot_curve(out / "progress.csv", out / "training_curve.png")
    print(f"trained {cfg.timesteps} agent-steps in {time.time() - t0:.0f} s; wrote {out}/final.zip and training_curve.png")
    env.close()
    return out / "final.zip"


if __name__ == "__main__":
    main(parse())
