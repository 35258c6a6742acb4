"""End-to-end MAPPO training throughput: live agent-steps/s, with the rollout / update split.

The workload is ``examples/train_mappo.py``'s default scenario (paper-medium, N = 6, 2 env
subprocesses), started from a checkpoint of the configuration's voxel front end that keeps its UAVs
alive (``START``). Absorbing slots
of crashed UAVs cost no physics, so only live slots count, and their share is printed beside the
rate. Each configuration in ``CONFIGS`` runs in the same process, one after the other.

Usage: python benchmarks/bench_train.py [--dynamics kinematic,pybullet] [--steps 6144] [--configs default,new]
                                        [--json out.json]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from _common import emit, machine, today

try:
    import torch
    from stable_baselines3.common.callbacks import BaseCallback

    from policies.features import VOXEL_PRESETS
    from policies.mappo import MAPPO
    from policies.vec_env import make_formation_vec_env
except ImportError:  # the train extra is not installed
    torch = None

PRETRAINED = Path(__file__).resolve().parents[1] / "policies" / "pretrained"
#: live starting points, one per voxel front end: the shipped checkpoint ("paper" encoder) and the
#: light-encoder behaviour clone of IAPF (see policies/pretrained/README.md)
START = {"paper": PRETRAINED / "mappo_paper_medium_n6.zip", "light": PRETRAINED / "mappo_light_bc_n6.zip"}

PAPER = dict(policy_kwargs=dict(features_extractor_kwargs=dict(voxel_preset="paper")))
LIGHT = dict(policy_kwargs=dict(features_extractor_kwargs=dict(voxel_preset="light")))
#: name -> (n_envs, MAPPO keywords, torch threads of the process). "default" is train_mappo.py's
#: configuration before the throughput work, "threads2" its default now (the same learning, 2
#: learner threads), "new" the faster candidate without shown learning parity; "light" and
#: "new-b768" take one lever at a time.
CONFIGS: dict[str, tuple[int, dict, int]] = {
    "default": (2, dict(n_steps=128, batch_size=256, n_epochs=10, **PAPER), 1),
    "threads2": (2, dict(n_steps=128, batch_size=256, n_epochs=10, learner_threads=2, **PAPER), 1),
    "light": (2, dict(n_steps=128, batch_size=256, n_epochs=10, learner_threads=2, **LIGHT), 1),
    "new": (2, dict(n_steps=128, batch_size=256, n_epochs=5, learner_threads=2, **LIGHT), 1),
    "new-b768": (2, dict(n_steps=128, batch_size=768, n_epochs=5, learner_threads=2, **LIGHT), 1),
}


class PhaseClock(BaseCallback if torch is not None else object):
    """Wall time of rollouts and updates, and the live share of the collected slot-steps."""

    def __init__(self) -> None:
        super().__init__()
        self.rollout_s = 0.0
        self.slots = self.live = 0
        self._t = 0.0

    def _on_rollout_start(self) -> None:
        self._t = time.perf_counter()

    def _on_rollout_end(self) -> None:
        self.rollout_s += time.perf_counter() - self._t

    def _on_step(self) -> bool:
        infos = self.locals["infos"]
        self.slots += len(infos)
        self.live += sum(bool(i.get("active", True)) for i in infos)
        return True


def measure(name: str, dynamics: str, steps: int) -> dict:
    n_envs, hyper, threads = CONFIGS[name]
    torch.set_num_threads(threads)
    venv = make_formation_vec_env(n_envs, subprocess=n_envs > 1, seed=0, scenario="paper-medium", num_uavs=6,
                                  dynamics=dynamics)
    hyper = {"learning_rate": 3e-4, "ent_coef": 0.01, **hyper}
    preset = hyper.pop("policy_kwargs")["features_extractor_kwargs"]["voxel_preset"]
    # weights only: the start checkpoints predate the env's primitive_mask entry (the policy applies it)
    model = MAPPO.from_weights(str(START[preset]), venv, seed=0, **hyper)
    fe = model.policy.features_extractor
    if fe.voxel_pool != VOXEL_PRESETS[preset]["pool"]:
        raise RuntimeError(f"{START[preset].name} does not hold the {preset!r} voxel front end")
    clock = PhaseClock()
    t0 = time.perf_counter()
    model.learn(steps, callback=clock, reset_num_timesteps=True)
    total = time.perf_counter() - t0
    venv.close()
    live_share = clock.live / max(clock.slots, 1)
    return {"config": name, "dynamics": dynamics, "agent_steps": clock.slots, "live_share": live_share,
            "live_agent_steps_per_s": clock.live / total, "total_s": total, "rollout_s": clock.rollout_s,
            "update_s": total - clock.rollout_s, "threads": threads, "n_envs": n_envs, **hyper}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dynamics", default="kinematic,pybullet")
    ap.add_argument("--steps", type=int, default=6144, help="agent-steps per measurement (slots of all envs)")
    ap.add_argument("--configs", default=",".join(CONFIGS))
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    if torch is None:
        print("bench_train: skipped, torch and stable-baselines3 are not installed (pip install -e '.[train]')")
        return
    rows = []
    for dynamics in [d for d in args.dynamics.split(",") if d]:
        for name in [c for c in args.configs.split(",") if c]:
            r = measure(name, dynamics, args.steps)
            rows.append(r)
            print(f"{name:10s} {dynamics:9s} {r['live_agent_steps_per_s']:7.1f} live agent-steps/s "
                  f"(live share {100 * r['live_share']:.0f}%), rollout {r['rollout_s']:.1f} s, update {r['update_s']:.1f} s",
                  flush=True)
    emit({"date": today(), "machine": machine(), "rows": rows}, args.json)


if __name__ == "__main__":
    main()
