"""Policy speed: decision latency per UAV (eager and TorchScript, one thread) and training throughput.

Latency: the deterministic actor on a batch of N agent observations (N = 1, 6, 16, 64), median of
``--repeats`` calls after warm-up. Training: end-to-end MAPPO agent-steps/s (rollouts and updates)
for N = 6 on ``paper-medium`` in both dynamics modes, with the settings of examples/train_mappo.py.

Usage: python benchmarks/bench_policy.py [--repeats 50] [--train-steps 3072] [--json out.json]
"""

from __future__ import annotations

import argparse
import time

import torch
from _common import emit, machine, median_ms, today

from policies.export import DeterministicActor, example_inputs
from policies.mappo import MAPPO
from policies.vec_env import make_formation_vec_env

GOALS_MS_PER_UAV = {1: 1.0, 6: 0.5}


def latency_ms(fn, inputs, repeats: int) -> float:
    with torch.no_grad():
        return median_ms(lambda: fn(*inputs), repeats, warmup=5)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=50)
    ap.add_argument("--train-steps", type=int, default=3072)
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    torch.set_num_threads(1)
    venv = make_formation_vec_env(1, seed=0, scenario="paper-medium", num_uavs=6, dynamics="kinematic")
    model = MAPPO(venv, seed=0, device="cpu")
    venv.close()
    actor = DeterministicActor(model.policy).eval()
    rows = []
    for n in (1, 6, 16, 64):
        inputs = example_inputs(model.policy, n)
        with torch.no_grad():
            script = torch.jit.freeze(torch.jit.trace(actor, inputs))
        eager, frozen = latency_ms(actor, inputs, args.repeats), latency_ms(script, inputs, args.repeats)
        rows.append({"batch": n, "eager_ms": eager, "eager_ms_per_uav": eager / n, "torchscript_ms": frozen,
                     "torchscript_ms_per_uav": frozen / n, "goal_ms_per_uav": GOALS_MS_PER_UAV.get(n)})
        print(f"batch {n:3d}: eager {eager:6.2f} ms ({eager / n:.3f}/UAV)  torchscript {frozen:6.2f} ms ({frozen / n:.3f}/UAV)", flush=True)
    params = sum(p.numel() for p in model.policy.parameters())
    actor_params = sum(p.numel() for p in actor.parameters())
    train = []
    for dynamics in ("kinematic", "pybullet"):
        venv = make_formation_vec_env(2, subprocess=True, seed=0, scenario="paper-medium", num_uavs=6, dynamics=dynamics)
        m = MAPPO(venv, n_steps=128, batch_size=512, n_epochs=4, seed=0, device="cpu")
        t0 = time.perf_counter()
        m.learn(args.train_steps)
        rate = args.train_steps / (time.perf_counter() - t0)
        venv.close()
        train.append({"dynamics": dynamics, "agent_steps_per_s": rate})
        print(f"training, N=6, {dynamics}: {rate:.0f} agent-steps/s (2 env copies in subprocesses)", flush=True)
    out = {"date": today(), "machine": machine(),
           "params": params, "actor_params": actor_params, "latency": rows, "training": train}
    emit(out, args.json)


if __name__ == "__main__":
    main()
