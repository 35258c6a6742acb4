"""Warm-start the graph MAPPO policy by imitating a classical expert (DAgger + behaviour cloning).

    python examples/pretrain_imitation.py --expert iapf --episodes 12 --rounds 3 --out runs/bc
    python examples/train_mappo.py --resume runs/bc/final.zip ...   # optional PPO fine-tuning

Round 0 flies the expert only (unless ``--init`` gives a student already); each later round flies
the current student (the expert acts with probability ``beta``, halved every round) and labels
every visited state with the expert's action. The student flies with its primitive mask
(``--mask-horizon``, ``--mask-margin``), as it is deployed. ``--init <checkpoint> --dynamics pybullet``
refines a trained policy in full physics (the campaign's DAgger stage,
policies/pretrained/campaign/README.md).
After each round the policy is re-fitted on everything collected so far. The expert reads the
obstacle map; the student only gets its own observation (voxels, graph, self state).
Writes <out>/final.zip (a MAPPO checkpoint), <out>/bc_log.json, <out>/config.json and the curve of the
behaviour-cloning fits: <out>/bc_progress.csv (one row per epoch) and <out>/training_curve.png;
SB3's logger writes the same per epoch to <out>/progress.csv (and ``--tensorboard DIR``).
"""

from __future__ import annotations

import functools
import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from _config import config_parser
from _curves import line_plot
from stable_baselines3.common.logger import CSVOutputFormat, Logger, make_output_format
from tqdm.auto import tqdm

from gym_uav_formation.action_mask import MaskConfig
from gym_uav_formation.baselines import IAPFController, VRBController
from gym_uav_formation.rewards import RewardConfig
from policies.controllers import PolicyController
from policies.imitation import Dataset, behaviour_clone, collect
from policies.mappo import MAPPO
from policies.vec_env import make_formation_vec_env

EXPERTS = {"iapf": IAPFController, "vrb": VRBController}


@dataclass
class Config:
    scenario: str = "paper-medium"
    num_uavs: int = 6
    dynamics: str = "kinematic"
    expert: str = "iapf"
    expert_obstacle_margin: float = 0.4  # clearances [m] the expert's primitive choice keeps (larger = more cautious)
    expert_neighbour_margin: float = 0.5
    episodes: int = 12  # per round
    rounds: int = 3  # round 0 = expert only, then DAgger rounds
    beta: float = 0.5  # expert probability in round 1, halved every later round
    epochs: int = 4  # behaviour-cloning epochs after each round
    batch_size: int = 256
    learning_rate: float = 3e-4
    seed: int = 1000  # episode seeds start here (evaluation uses 0-9)
    out: str = "runs/bc"
    torch_threads: int = 2
    lambda_s: float = 0.1  # the same reward as examples/train_mappo.py (the paper's weight on the scaled snap), for the value targets
    init: str = ""  # start from this checkpoint instead of a fresh policy
    voxel_preset: str = "paper"  # voxel front end of a fresh policy (policies.features.VOXEL_PRESETS), as train_mappo.py
    student_shield: bool = False  # fly the student behind its collision shield (as it is deployed)
    tensorboard: str = ""  # also log the cloning fits to this TensorBoard directory (SB3's logger)
    progress: bool = False  # a progress bar over the cloning epochs
    # the primitive mask of the env (gym_uav_formation.action_mask.MaskConfig): the student flies with it,
    # and the checkpoint records it (as examples/train_mappo.py --mask-horizon/--mask-margin)
    mask_horizon: float = 1.0  # s
    mask_margin: float = 0.3  # m


def parse() -> Config:
    ap = config_parser(Config, __doc__.splitlines()[0])
    cfg = Config(**vars(ap.parse_args()))
    if cfg.expert not in EXPERTS:
        ap.error(f"--expert must be one of {sorted(EXPERTS)}")
    return cfg


def env_kwargs(cfg: Config) -> dict:
    return dict(scenario=cfg.scenario, num_uavs=cfg.num_uavs, dynamics=cfg.dynamics, reward=RewardConfig(lambda_s=cfg.lambda_s),
                mask_config=MaskConfig(horizon=cfg.mask_horizon, margin=cfg.mask_margin))


def main(cfg: Config) -> Path:
    torch.set_num_threads(cfg.torch_threads)
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.json").write_text(json.dumps(asdict(cfg), indent=1))
    venv = make_formation_vec_env(1, seed=cfg.seed, **env_kwargs(cfg))  # gives the model its spaces
    policy_kwargs = dict(features_extractor_kwargs=dict(voxel_preset=cfg.voxel_preset))
    # from_weights: a checkpoint from before the env's primitive_mask entry loads too; keep_progress:
    # the result resumes the PPO run of --init (its step count and optimizer groups)
    model = (MAPPO.from_weights(cfg.init, venv, seed=cfg.seed, keep_progress=True) if cfg.init
             else MAPPO(venv, seed=cfg.seed, device="cpu", policy_kwargs=policy_kwargs))
    formats = [make_output_format("stdout", str(out)), CSVOutputFormat(str(out / "progress.csv"))]
    if cfg.tensorboard:
        formats.append(make_output_format("tensorboard", cfg.tensorboard))
    logger = Logger(str(out), formats)
    bar = tqdm(total=cfg.rounds * cfg.epochs, unit="epoch", disable=not cfg.progress)
    data, log = Dataset(), []
    t0 = time.time()
    first_student_round = 0 if cfg.init else 1
    for rnd in range(cfg.rounds):
        seeds = range(cfg.seed + rnd * cfg.episodes, cfg.seed + (rnd + 1) * cfg.episodes)
        beta = 1.0 if rnd < first_student_round else cfg.beta / 2 ** (rnd - first_student_round)
        student = None if rnd < first_student_round else PolicyController(model.policy, shield=cfg.student_shield)

        def progress(seed: int, metrics: dict) -> None:
            keys = ("tracking_error_m", "collision_rate_pct", "formation_error_pct")
            print(f"round {rnd} seed {seed}: " + ", ".join(f"{k} {metrics.get(k, float('nan')):.3g}" for k in keys), flush=True)

        expert = functools.partial(EXPERTS[cfg.expert], obstacle_margin=cfg.expert_obstacle_margin,
                                   neighbour_margin=cfg.expert_neighbour_margin)
        collect(env_kwargs(cfg), expert, seeds, student=student, beta=beta, rng_seed=cfg.seed + rnd,
                dataset=data, progress=progress)
        print(f"round {rnd}: {len(data)} samples after {time.time() - t0:.0f} s; fitting", flush=True)
        def log_epoch(epoch: int, row: dict, rnd: int = rnd) -> None:
            for k, v in row.items():
                logger.record(f"bc/{k}", v)
            logger.record("bc/round", rnd)
            logger.record("bc/samples", len(data))
            logger.dump(step=rnd * cfg.epochs + epoch)
            bar.update(1)

        hist = behaviour_clone(model.policy, data, epochs=cfg.epochs, batch_size=cfg.batch_size,
                               learning_rate=cfg.learning_rate, seed=cfg.seed + rnd, log=log_epoch)
        log.append({"round": rnd, "beta": beta, "samples": len(data), "epochs": hist, "elapsed_s": time.time() - t0})
        model.save(out / f"round{rnd}.zip")
        (out / "bc_log.json").write_text(json.dumps(log, indent=1))
    bar.close()
    logger.close()
    model.save(out / "final.zip")
    venv.close()
    write_curve(log, out)
    print(f"wrote {out}/final.zip after {time.time() - t0:.0f} s")
    return out / "final.zip"


def write_curve(log: list[dict], out: Path) -> None:
    """bc_progress.csv (round, epoch, samples and the fit's losses per epoch) and its primitive-accuracy curve."""
    rows = [{"round": r["round"], "epoch": e, "samples": r["samples"], **row}
            for r in log for e, row in enumerate(r["epochs"])]
    if not rows:
        return
    keys = list(rows[0])
    with (out / "bc_progress.csv").open("w") as f:
        f.write(",".join(keys) + "\n" + "".join(",".join(str(row[k]) for k in keys) + "\n" for row in rows))
    plot_curve(out / "bc_progress.csv", out / "training_curve.png")


def plot_curve(progress_csv: Path, out_png: Path) -> None:
    """The primitive accuracy of every cloning epoch, from bc_progress.csv (grey lines: DAgger rounds).

    ``python -c "import sys; sys.path.insert(0, 'examples'); import pretrain_imitation as p;
    p.plot_curve(p.Path('policies/pretrained/bc_progress.csv'), p.Path('policies/pretrained/training_curve.png'))"``
    redraws the shipped checkpoint's curve from its committed data.
    """
    import csv

    rows = list(csv.DictReader(progress_csv.open()))
    acc = [float(r.get("primitive_accuracy") or "nan") for r in rows]
    starts = [i for i, r in enumerate(rows) if int(r["epoch"]) == 0][1:]
    line_plot(range(len(rows)), acc, "behaviour cloning (grey lines: DAgger rounds)", out_png,
              marks=starts, xlabel="epoch (all rounds)", ylabel="primitive accuracy (matches the expert)")


if __name__ == "__main__":
    main(parse())
