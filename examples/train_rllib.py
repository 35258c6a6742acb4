"""Train the graph MAPPO policy with Ray RLlib (PPO, new API stack) on FormationTracking-v0.

    pip install -e ".[train,rllib]"        # in a venv of its own: ray 2.60 pins gymnasium 1.2.2
    python examples/train_rllib.py --scenario paper-low --num-uavs 6 --iterations 130 --out runs/rllib
    python examples/train_rllib.py --address auto ...      # on a running Ray cluster (docs/rllib.md)

The same env (through RLlib's ParallelPettingZooEnv) and the same networks as the SB3 trainer
(``policies.rllib``). Every run writes <out>/checkpoint (an ``Algorithm.save_to_path`` directory,
replaced every ``--checkpoint-every`` iterations and at the end), <out>/progress.jsonl (one line per
iteration; drawn in <out>/training_curve.png) and TensorBoard event files in <out>/logs with every numeric entry of RLlib's result
dict, flattened as Tune's TBX logger does (``tensorboard --logdir <out>/logs``). Without Tune,
``Algorithm`` logs nothing itself in ray 2.60 (it has no ``logger_creator``).

- ``--iterations`` is the run's total: ``--resume auto`` continues <out>/checkpoint up to it.
- ``--keep-checkpoints`` also keeps a copy of every checkpoint in <out>/checkpoints/iteration_<n>,
  for scoring them on validation seeds afterwards.
- Evaluate the result like any controller: ``uav-formation eval --controller <out>/checkpoint``.
- Keep training seeds away from the validation (100+) and test (0-9) seeds.
"""
from __future__ import annotations

import json
import math
import numbers
import shutil
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import ray
from _config import config_parser
from ray.rllib.utils.metrics import ENV_RUNNER_RESULTS, LEARNER_RESULTS
from ray.tune.utils import flatten_dict
from tensorboardX import SummaryWriter

from policies.rllib.algorithm import MODULE_ID, ppo_config, restore


@dataclass
class Config:
    scenario: str = "paper-low"
    num_uavs: int = 6
    dynamics: str = "kinematic"
    iterations: int = 130  # the run's total PPO iterations (130 x 1536 = 2 x 10^5 agent-steps)
    num_env_runners: int = 2  # sampling actors (0 = sample in the learner's process); 2 is fastest on 2 cores
    rollout_fragment_length: int = 128  # env steps per runner per fragment
    train_batch_size: int = 1536  # agent-steps per iteration (N = 6: 256 env steps)
    minibatch_size: int = 256
    num_epochs: int = 5
    lr: float = 3e-4
    entropy_coeff: float = 0.01
    crash_penalty: float = 50.0
    seed: int = 2000  # training seeds (validation is 100+, test 0-9)
    out: str = "runs/rllib"
    resume: str = ""  # "auto": continue <out>/checkpoint when it exists; or a checkpoint directory
    address: str = ""  # an existing Ray cluster ("auto" or host:port); empty starts a local Ray
    checkpoint_every: int = 10  # iterations
    keep_checkpoints: bool = False  # also keep each checkpoint as <out>/checkpoints/iteration_<n> (to compare them)
    # the refinement's initial log-std (GraphMAPPOPolicy's log_std_init); a new run only, a resume keeps its own
    log_std_init: float = -0.5


def parse() -> Config:
    return Config(**vars(config_parser(Config, __doc__.splitlines()[0]).parse_args()))


def env_config(cfg: Config) -> dict:
    """The keywords of FormationTrackingEnv that every env runner builds its env from."""
    return dict(scenario=cfg.scenario, num_uavs=cfg.num_uavs, dynamics=cfg.dynamics, crash_penalty=cfg.crash_penalty)


def save(algo, out: Path) -> Path:
    """<out>/checkpoint, replaced whole (written beside it first, so a stop mid-save keeps the old one)."""
    tmp, final = out / "checkpoint.tmp", out / "checkpoint"
    shutil.rmtree(tmp, ignore_errors=True)
    algo.save_to_path(str(tmp.resolve()))
    shutil.rmtree(final, ignore_errors=True)
    tmp.rename(final)
    return final


def summary(result: dict) -> dict:
    """The numbers printed per iteration; the return is per UAV, as SB3's ``ep_rew_mean`` of the MAPPO trainer."""
    runners, learner = result.get(ENV_RUNNER_RESULTS, {}), result.get(LEARNER_RESULTS, {}).get(MODULE_ID, {})
    per_agent = runners.get("agent_episode_returns_mean", {})
    return {"iteration": result["training_iteration"],
            "agent_steps": int(sum(runners.get("num_agent_steps_sampled_lifetime", {}).values())),
            "return_per_uav": float(sum(per_agent.values()) / len(per_agent)) if per_agent else float("nan"),
            "episode_len_mean": float(runners.get("episode_len_mean", float("nan"))),
            "policy_loss": float(learner.get("policy_loss", float("nan"))),
            "vf_loss": float(learner.get("vf_loss", float("nan"))),
            "entropy": float(learner.get("entropy", float("nan"))),
            "entropy_coeff": float(learner.get("curr_entropy_coeff", float("nan")))}


def trim_progress(progress: Path, iteration: int) -> None:
    """Drop rows past the resumed checkpoint: a chunk stopped between checkpoints logged iterations that run again."""
    if progress.exists():
        lines = [line for line in progress.read_text().splitlines() if line.strip()]
        progress.write_text("".join(line + "\n" for line in lines if json.loads(line)["iteration"] <= iteration))


def plot_curve(progress: Path, out_png: Path) -> None:
    """Return per UAV and episode length against agent-steps, from <out>/progress.jsonl (every chunk)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    rows = [json.loads(line) for line in progress.read_text().splitlines() if line.strip()]
    rows = [r for r in rows if math.isfinite(r["return_per_uav"])]
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    for ax, key, label in zip(axes, ("return_per_uav", "episode_len_mean"), ("mean episode return per UAV", "mean episode length (steps)")):
        ax.plot([r["agent_steps"] for r in rows], [r[key] for r in rows], lw=1.5)
        ax.set_xlabel("agent-steps")
        ax.xaxis.set_major_formatter(matplotlib.ticker.FuncFormatter(lambda v, _: f"{v / 1e3:.0f}k"))
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    fig.suptitle("graph MAPPO on RLlib")
    fig.tight_layout()
    fig.savefig(out_png, dpi=110)
    plt.close(fig)


def main(cfg: Config) -> Path:
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    ray.init(address=cfg.address or None, include_dashboard=False, ignore_reinit_error=True)
    algo_cfg = ppo_config(env_config(cfg), num_env_runners=cfg.num_env_runners,
                          rollout_fragment_length=cfg.rollout_fragment_length, train_batch_size=cfg.train_batch_size,
                          minibatch_size=cfg.minibatch_size, num_epochs=cfg.num_epochs, lr=cfg.lr,
                          entropy_coeff=cfg.entropy_coeff, seed=cfg.seed,
                          policy_kwargs={"log_std_init": cfg.log_std_init})
    algo = algo_cfg.build_algo()
    resume = out / "checkpoint" if cfg.resume == "auto" else Path(cfg.resume) if cfg.resume else None
    if resume is not None and resume.is_dir():
        restore(algo, str(resume))  # the restore, and the weights pushed to the env runners
        print(f"resumed {resume} at iteration {algo.iteration}")
        trim_progress(out / "progress.jsonl", algo.iteration)
    (out / f"config-{algo.iteration}.json").write_text(json.dumps(asdict(cfg), indent=1))
    writer = SummaryWriter(str(out / "logs"))
    t0 = time.time()
    while algo.iteration < cfg.iterations:
        result = algo.train()
        row = {**summary(result), "elapsed_s": round(time.time() - t0, 1)}
        print(json.dumps(row))
        with (out / "progress.jsonl").open("a") as f:
            f.write(json.dumps(row) + "\n")
        for key, value in flatten_dict(result, delimiter="/").items():
            if isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value):
                writer.add_scalar(key, value, global_step=row["agent_steps"])
        writer.flush()
        if algo.iteration % cfg.checkpoint_every == 0:
            saved = save(algo, out)
            if cfg.keep_checkpoints:
                shutil.copytree(saved, out / "checkpoints" / f"iteration_{algo.iteration}", dirs_exist_ok=True)
    final = save(algo, out)
    plot_curve(out / "progress.jsonl", out / "training_curve.png")
    print(f"wrote {final} (iteration {algo.iteration}); evaluate: uav-formation eval --controller {final}")
    writer.close()
    algo.stop()
    ray.shutdown()
    return final


if __name__ == "__main__":
    main(parse())
