"""Policy speed: decision latency per UAV (eager and TorchScript, one thread) and training throughput.

Latency: the deterministic actor on a batch of N agent observations (N = 1, 6, 16, 64), median of
``--repeats`` calls after warm-up. Deployed latency: the whole ``PolicyController.act()`` of
``--checkpoint`` at N = 6 on live observations (a full-physics paper-medium episode flown by the
same controller), with the primitive mask computed inside ``act()`` from each observation (the
entry is removed first), eager and TorchScript, beside the mask alone. Training: end-to-end MAPPO agent-steps/s (rollouts and updates)
for N = 6 on ``paper-medium`` in both dynamics modes, with the settings of examples/train_mappo.py.

Usage: python benchmarks/bench_policy.py [--repeats 50] [--train-steps 3072] [--checkpoint zip] [--json out.json]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch
from _common import emit, machine, median_ms, today

from policies.controllers import PRETRAINED, load_policy
from policies.export import DeterministicActor, example_inputs
from policies.mappo import MAPPO
from policies.vec_env import make_formation_vec_env

GOALS_MS_PER_UAV = {1: 1.0, 6: 0.5}


def latency_ms(fn, inputs, repeats: int) -> float:
    with torch.no_grad():
        return median_ms(lambda: fn(*inputs), repeats, warmup=5)


def live_observations(checkpoint: str, decisions: int = 40):
    """Observation dicts of N = 6 on paper-medium (full physics, seed 100) flown by the checkpoint, every
    4th decision, and the env that made them (still open: the timed controllers are reset with it)."""
    from gym_uav_formation.envs import FormationTrackingEnv

    ctrl = load_policy(checkpoint, primitive_mask=True)
    env = FormationTrackingEnv("paper-medium", num_uavs=6, dynamics="pybullet", max_steps=decisions, **ctrl.env_kwargs)
    obs, _ = env.reset(seed=100)
    ctrl.reset({"env": env})
    out = []
    while env.agents:
        if env.steps % 4 == 0 and len(obs) == 6:
            out.append({a: {k: v for k, v in o.items() if k != "primitive_mask"} for a, o in obs.items()})
        obs, *_ = env.step(ctrl.act(obs))
        obs = {a: obs[a] for a in env.agents}
    return out, env


def deployed_latency(checkpoint: str, repeats: int) -> dict:
    from gym_uav_formation.action_mask import observations_mask

    frames, env = live_observations(checkpoint)
    out = {"checkpoint": checkpoint, "frames": len(frames)}
    for name, kw in (("eager", {}), ("torchscript", {"torchscript": True})):
        ctrl = load_policy(checkpoint, primitive_mask=True, **kw)
        ctrl.reset({"env": env})  # the env's action semantics for the masks computed inside act()
        ctrl.act(frames[0])  # traces the TorchScript actor
        times = [median_ms(lambda f=f: ctrl.act(f), repeats, warmup=2) for f in frames]
        out[f"{name}_act_ms_per_uav"] = float(np.median(times)) / 6

    kwargs = ctrl._mask_kwargs  # what act() masks with: the env's action semantics, the checkpoint's mask
    out["mask_ms_per_uav"] = float(np.median([median_ms(lambda f=f: observations_mask(list(f.values()), **kwargs), repeats,
                                                        warmup=2) for f in frames])) / 6
    env.close()
    print(f"deployed act() at N=6, mask inside: eager {out['eager_act_ms_per_uav']:.3f} ms/UAV, torchscript "
          f"{out['torchscript_act_ms_per_uav']:.3f} ms/UAV (mask alone {out['mask_ms_per_uav']:.3f}); goal <= 0.5", flush=True)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=50)
    ap.add_argument("--train-steps", type=int, default=3072)
    ap.add_argument("--json", default=None)
    ap.add_argument("--checkpoint", default=str(PRETRAINED), help="the controller whose act() is timed")
    args = ap.parse_args()
    torch.set_num_threads(1)
    deployed = deployed_latency(args.checkpoint, args.repeats)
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
    for dynamics in ("kinematic", "pybullet") if args.train_steps > 0 else ():  # --train-steps 0 skips this part
        venv = make_formation_vec_env(2, subprocess=True, seed=0, scenario="paper-medium", num_uavs=6, dynamics=dynamics)
        m = MAPPO(venv, n_steps=128, batch_size=512, n_epochs=4, seed=0, device="cpu")
        t0 = time.perf_counter()
        m.learn(args.train_steps)
        rate = args.train_steps / (time.perf_counter() - t0)
        venv.close()
        train.append({"dynamics": dynamics, "agent_steps_per_s": rate})
        print(f"training, N=6, {dynamics}: {rate:.0f} agent-steps/s (2 env copies in subprocesses)", flush=True)
    out = {"date": today(), "machine": machine(),
           "params": params, "actor_params": actor_params, "latency": rows, "deployed": deployed,
           "training": train}
    emit(out, args.json)


if __name__ == "__main__":
    main()
