"""Train the graph MAPPO policy on FormationTracking-v0.

    python examples/train_mappo.py --scenario paper-medium --num-uavs 6 --dynamics kinematic \\
        --timesteps 500000 --n-envs 2 --seed 1000 --out runs/mappo

Every run writes <out>/checkpoints/*.zip, <out>/latest.zip (the newest checkpoint, optimizer and
ValueNorm state included), <out>/progress*.csv (SB3's CSV logger, one file per chunk),
<out>/final.zip and <out>/training_curve.png (reward, collisions and tracking against agent-steps).

- ``--timesteps`` is the run's total in agent-steps. ``--resume auto`` continues <out>/latest.zip
  (``--resume <zip>`` any checkpoint) up to that total, so a long run is a sequence of chunks
  that each stop wherever the session does.
- ``--init <zip>`` starts from another checkpoint's weights (e.g. the imitation warm start),
  whatever its observation space; ``--critic-warmup`` then trains the critic alone at first, and
  ``--value-norm-restart keep-weights`` (or ``keep-values``: the value head rescaled so that its values are
  unchanged) restarts the checkpoint's ValueNorm statistics from the first rollout (ignored on ``--resume``).
  ``--init-logit-scale``/``--init-log-std`` shape that warm start (and an ``--anchor init`` teacher);
  a resumed model keeps its own, and a warning says so.
- ``--mask-horizon``/``--mask-margin`` set the primitive mask the policy trains with; its
  checkpoints record them, so a resume or a deployment keeps the mask it last trained with.
- ``--obstacles`` overrides the scenario's cylinder count (a preset or a number), for training in a
  denser field than the one the policy is scored in.
- Keep training seeds away from the validation (100+) and test (0-9) seeds.
"""
from __future__ import annotations

import csv
import json
import os
import time
import warnings
from collections import deque
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Optional, Sequence

import numpy as np
import torch
from _config import check_mask_fallback_tolerance, config_parser, mask_config
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.logger import CSVOutputFormat, Logger, make_output_format
from stable_baselines3.common.save_util import load_from_zip_file

from gym_uav_formation.rewards import RewardConfig
from gym_uav_formation.sim.obstacles import DENSITY_PRESETS
from policies.anchor import AnchorPhase
from policies.mappo import MAPPO
from policies.vec_env import make_formation_vec_env


@dataclass
class Config:
    scenario: str = "paper-medium"
    # the scenario's cylinders, or a density preset ("low", "medium", "high") or a count: a denser field than
    # the one deployed makes the rare crashes that PPO learns from more frequent
    obstacles: str = ""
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
    clip_range: float = 0.2
    target_kl: float = 0.0  # stop a PPO update's epochs early past this KL (SB3's target_kl); 0 = never
    seed: int = 0
    out: str = "runs/mappo"
    resume: str = ""  # a checkpoint to continue, or "auto": <out>/latest.zip when it exists
    init: str = ""  # start from this checkpoint's weights (its architecture; the optimizer starts fresh)
    critic_warmup: int = 0  # agent-steps at the start during which only the critic learns
    value_norm_restart: str = ""  # a new run or --init: "keep-values" or "keep-weights" restarts the ValueNorm statistics at the first update (MAPPO)
    actor_lr_scale: float = 1.0  # the actor and shared encoders learn at this times the learning rate
    critic_detach: bool = False  # the value loss does not train the shared observation encoders (a new run or --init)
    # with --init: sharpen the imitated policy for sampling; its deterministic actions stay the same.
    # Sampled as cloned, it loses most of its UAVs (its categorical spreads over the expert's
    # neighbours, its refinement std is 0.18), so PPO would first learn from crashes it never makes
    init_logit_scale: float = 1.0  # primitive logits x this (a colder categorical, the same argmax)
    init_log_std: float = 0.0  # refinement log-std set to this; 0 = keep the checkpoint's
    # keep the actor near a teacher (policies.anchor): "init" = the --init policy as sharpened above, or a zip;
    # after every PPO update, anchor_epochs passes of KL(teacher || actor) at anchor_learning_rate.
    # Not stored in checkpoints: pass the same flags (and --init-logit-scale/--init-log-std) when resuming
    anchor: str = ""
    anchor_learning_rate: float = 1e-5
    anchor_epochs: int = 1
    checkpoint_every: int = 50_000  # agent-steps
    torch_threads: int = 1
    tensorboard: str = ""  # also log to this TensorBoard directory (SB3's TensorBoard output)
    progress: bool = False  # SB3's progress bar
    lambda_s: float = 0.1  # the paper's smoothness weight, on the snap in units of RewardConfig.snap_scale (100 m/s^4)
    lambda_z: float = 0.0  # formation-size weight (RewardConfig.lambda_z): not in the paper's eq. 8, so 0 by default
    # the size error's weight in the observed guidance gradient (the env's guidance_size_weight; the policy
    # records it and deploys with it): not in the paper, whose Laplacian gradient carries no size, so 0
    guidance_size_weight: float = 0.0
    guidance_size_scale: float = 1.0  # the size that term asks for, in multiples of the template's RMS radius
    ent_coef: float = 0.01
    # kinematic bodies pass through cylinders, full physics flips the Crazyflie on any touch: with
    # collision_terminates the kinematic env ends a UAV at its first contact, as pybullet does
    collision_terminates: bool = False
    collision_penalty: float = 10.0
    crash_penalty: float = 50.0
    # the primitive mask's look-ahead and margin (gym_uav_formation.action_mask.MaskConfig); the policy
    # records them in its checkpoints, and deployment computes the same mask
    mask_horizon: float = 1.0  # s
    mask_margin: float = 0.3  # m
    mask_open_far_face: bool = False  # free depth columns do not block beyond range - margin (MaskConfig.open_far_face)
    mask_fallback_brake: bool = False  # where no primitive is clear, the env flies a stop (MaskConfig.fallback_brake)
    mask_fallback_tolerance: float = -1.0  # m; >= 0: where no primitive is clear, all within this of the clearest stay allowed (MaskConfig.fallback_tolerance); < 0: the clearest alone


def parse() -> Config:
    ap = config_parser(Config, __doc__.splitlines()[0])
    cfg = Config(**vars(ap.parse_args()))
    check_mask_fallback_tolerance(ap, cfg)
    try:
        obstacles_spec(cfg)
    except ValueError as err:
        ap.error(f"--obstacles: {err}")
    return cfg


def obstacles_spec(cfg: Config) -> dict:
    """The env's ``obstacles`` keyword from ``--obstacles`` ({} keeps the scenario's)."""
    spec = cfg.obstacles.strip()
    if not spec:
        return {}
    if spec.isdigit():
        return {"obstacles": int(spec)}
    if spec not in DENSITY_PRESETS:
        raise ValueError(f"{spec!r} is neither a count nor one of {sorted(DENSITY_PRESETS)}")
    return {"obstacles": spec}


def make_env(cfg: Config, seed: Optional[int] = None):
    return make_formation_vec_env(cfg.n_envs, subprocess=cfg.n_envs > 1, seed=cfg.seed if seed is None else seed, scenario=cfg.scenario,
                                  num_uavs=cfg.num_uavs, dynamics=cfg.dynamics, reward=RewardConfig(lambda_s=cfg.lambda_s, lambda_z=cfg.lambda_z),
                                  collision_terminates=cfg.collision_terminates, collision_penalty=cfg.collision_penalty,
                                  crash_penalty=cfg.crash_penalty,
                                  mask_config=mask_config(cfg), guidance_size_weight=cfg.guidance_size_weight,
                                  guidance_size_scale=cfg.guidance_size_scale,
                                  **obstacles_spec(cfg))


def resume_path(cfg: Config) -> str:
    if cfg.resume == "auto":
        latest = Path(cfg.out) / "latest.zip"
        return str(latest) if latest.is_file() else ""
    return cfg.resume


class Checkpoints(BaseCallback):
    """Every ``every`` agent-steps: ``checkpoints/mappo_<steps>_steps.zip`` and ``latest.zip`` (replaced atomically)."""

    def __init__(self, every: int, out: Path) -> None:
        super().__init__()
        self.every, self.out = every, out
        self.last = None

    def _on_training_start(self) -> None:
        self.last = self.num_timesteps

    def _on_step(self) -> bool:
        if self.num_timesteps - self.last >= self.every:
            self.save()
        return True

    def save(self) -> None:
        self.last = self.num_timesteps
        (self.out / "checkpoints").mkdir(parents=True, exist_ok=True)
        self.model.save(self.out / "checkpoints" / f"mappo_{self.num_timesteps}_steps.zip")
        tmp = self.out / "latest.tmp.zip"
        self.model.save(tmp)
        os.replace(tmp, self.out / "latest.zip")


class EpisodeMetrics(BaseCallback):
    """Logs the env's episode metrics (mean over the last ``window`` finished episodes) as ``rollout/*``."""

    KEYS = ("tracking_error_m", "collision_rate_pct", "formation_error_pct", "alive_pct")

    def __init__(self, window: int = 20) -> None:
        super().__init__()
        self.recent = {k: deque(maxlen=window) for k in self.KEYS}

    def _on_step(self) -> bool:
        per_copy = self.training_env.num_agents
        for slot, info in enumerate(self.locals["infos"]):
            ep = info.get("episode_metrics")
            if ep is not None and slot % per_copy == 0:  # every slot of a finished copy carries it: count it once
                for k in self.KEYS:
                    if k in ep:
                        self.recent[k].append(float(ep[k]))
        return True

    def _on_rollout_end(self) -> None:
        for k, v in self.recent.items():
            if v:
                self.logger.record(f"rollout/{k}", float(np.mean(v)))


def progress_rows(out: Path) -> list[dict]:
    """Every chunk's SB3 CSV rows, in agent-step order."""
    rows = []
    for f in sorted(out.glob("progress*.csv")):
        rows += [r for r in csv.DictReader(f.open()) if r.get("time/total_timesteps")]
    return sorted(rows, key=lambda r: float(r["time/total_timesteps"]))


def plot_curve(rows: list[dict], out_png: Path, title: str = "graph MAPPO training",
               marks: Sequence[tuple[float, str]] = ()):
    """The paper's Fig. 5 panels against agent-steps: episode reward, collision rate and tracking error.

    ``marks``: ``(agent_step, label)`` pairs drawn as grey vertical lines (the stages of a lineage)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    def series(key):
        pts = [(float(r["time/total_timesteps"]), float(r[key])) for r in rows if r.get(key) not in (None, "")]
        return tuple(zip(*pts)) if pts else ((), ())

    panels = (("rollout/ep_rew_mean", "mean episode return per agent"), ("rollout/collision_rate_pct", "collision rate (%)"),
              ("rollout/tracking_error_m", "tracking error (m)"))
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6))
    for ax, (key, label) in zip(axes, panels):
        x, y = series(key)
        ax.plot(x, y, lw=1.5)
        ax.set_xlabel("agent-steps")
        ax.xaxis.set_major_formatter(matplotlib.ticker.FuncFormatter(lambda v, _: f"{v / 1e3:.0f}k"))
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        for step, text in marks:
            ax.axvline(step, color="0.6", lw=0.8, ls=":")
            ax.text(step, 1.0, f" {text}", transform=ax.get_xaxis_transform(), fontsize=7, color="0.35", va="top", rotation=90,
                    bbox=dict(fc="white", ec="none", alpha=0.7, pad=0.5))
    x, y = series("rollout/alive_pct")
    if x:
        twin = axes[1].twinx()
        twin.plot(x, y, color="tab:green", lw=1, ls="--")
        twin.set_ylabel("alive at end (%)", color="tab:green")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(out_png, dpi=110)
    plt.close(fig)
    return fig


def main(cfg: Config) -> Path:
    torch.set_num_threads(cfg.torch_threads)
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    resume = resume_path(cfg)
    start = int(load_from_zip_file(resume, device="cpu")[0]["num_timesteps"]) if resume else 0
    (out / f"config-{start}.json").write_text(json.dumps({**asdict(cfg), "resumed_from": resume}, indent=1))
    env = make_env(cfg, seed=cfg.seed + start)  # a continued run meets new episodes, not the first chunk's again
    hyper = dict(n_steps=cfg.n_steps, batch_size=cfg.batch_size, n_epochs=cfg.n_epochs, learning_rate=cfg.learning_rate,
                 ent_coef=cfg.ent_coef, clip_range=cfg.clip_range, target_kl=cfg.target_kl or None, seed=cfg.seed + start,
                 learner_threads=cfg.learner_threads or None, critic_warmup=cfg.critic_warmup,
                 actor_lr_scale=cfg.actor_lr_scale, value_norm_restart="" if resume else cfg.value_norm_restart)
    anchor_zip = cfg.init if cfg.anchor == "init" else cfg.anchor
    if anchor_zip:
        teacher = warm_start(anchor_zip, env, hyper, cfg.init_logit_scale, cfg.init_log_std or None).policy
        hyper["anchor"] = AnchorPhase(teacher, cfg.anchor_learning_rate, cfg.anchor_epochs)
    if resume and cfg.value_norm_restart:
        warnings.warn(f"resuming {resume}: --value-norm-restart is ignored (the run's statistics were restarted, "
                      "if at all, when it began)", stacklevel=1)
    if resume and (cfg.init_logit_scale != 1.0 or cfg.init_log_std):
        warnings.warn(f"resuming {resume}: --init-logit-scale and --init-log-std shape the --init warm start (and an "
                      "'init' anchor) only; the resumed model keeps its own logits and log-std", stacklevel=1)
    if resume:  # the command line, not the checkpoint, sets the hyperparameters of the continued run;
        # the architecture (voxel preset included) is the checkpoint's
        # (actor_lr_scale shapes the optimizer's parameter groups, so it stays the checkpoint's)
        model = MAPPO.load(resume, env=env, device="cpu", **{k: v for k, v in hyper.items() if k != "actor_lr_scale"})
    elif cfg.init:
        model = warm_start(cfg.init, env, hyper, cfg.init_logit_scale, cfg.init_log_std or None,
                           {"critic_detach": True} if cfg.critic_detach else None)
    else:
        policy_kwargs = dict(features_extractor_kwargs=dict(voxel_preset=cfg.voxel_preset), critic_detach=cfg.critic_detach)
        model = MAPPO(env, device="cpu", verbose=1, policy_kwargs=policy_kwargs, **hyper)
    csv_name = "progress.csv" if start == 0 else f"progress-{start:08d}.csv"
    formats = [make_output_format("stdout", str(out)), CSVOutputFormat(str(out / csv_name))]
    if cfg.tensorboard:
        formats.append(make_output_format("tensorboard", cfg.tensorboard))
    model.set_logger(Logger(str(out), formats))
    remaining = cfg.timesteps - start
    t0 = time.time()
    if remaining > 0:
        saver = Checkpoints(cfg.checkpoint_every, out)
        model.learn(remaining, callback=CallbackList([saver, EpisodeMetrics()]), reset_num_timesteps=False,
                    progress_bar=cfg.progress)
        saver.save()
    model.save(out / "final.zip")
    plot_curve(progress_rows(out), out / "training_curve.png")
    print(f"trained {model.num_timesteps - start} agent-steps in {time.time() - t0:.0f} s (total {model.num_timesteps}); "
          f"wrote {out}/final.zip, latest.zip and training_curve.png")
    env.close()
    return out / "final.zip"


def warm_start(init: str, env, hyper: dict, logit_scale: float = 1.0, log_std: Optional[float] = None,
               policy_overrides: Optional[dict] = None) -> MAPPO:
    """A new model on ``env`` with the architecture and weights of checkpoint ``init`` (:meth:`MAPPO.from_weights`),
    its primitive logits scaled by ``logit_scale`` and its refinement log-std set to ``log_std`` (see Config)."""
    model = MAPPO.from_weights(init, env, policy_overrides, verbose=1, **hyper)
    with torch.no_grad():
        model.policy.action_net.weight.mul_(logit_scale)
        model.policy.action_net.bias.mul_(logit_scale)
        if log_std is not None:
            model.policy.log_std.fill_(log_std)
    return model


if __name__ == "__main__":
    main(parse())
