"""Cost of the collision shield: decision latency of the shipped policy with and without it, side by side.

Real paper-medium observations (kinematic env, analytic voxels) for N = 1, 6 and 16 UAVs; the
deterministic ``PolicyController.act`` on one thread, median of ``--repeats`` calls after warm-up.
The shield plans all 15 primitives per UAV with the env's planner and checks them against the
UAV's depth image (``gym_uav_formation.shield``).

Usage: python benchmarks/bench_shield.py [--repeats 30] [--json out.json]
"""

from __future__ import annotations

import argparse

import torch
from _common import emit, machine, median_ms, today

from gym_uav_formation.envs import FormationTrackingEnv
from policies.controllers import load_pretrained


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=30)
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    torch.set_num_threads(1)
    bare, shielded = load_pretrained(shield=False), load_pretrained(shield=True)
    rows = []
    for n in (1, 6, 16):
        env = FormationTrackingEnv("paper-medium", num_uavs=n, dynamics="kinematic", **bare.env_kwargs)
        obs, _ = env.reset(seed=0)
        for _ in range(5):  # leave the start so that obstacles are in view
            obs, *_ = env.step(bare.act({a: obs[a] for a in env.agents}))
        live = {a: obs[a] for a in env.agents}
        env.close()
        t_bare = median_ms(lambda: bare.act(live), args.repeats, warmup=3)
        t_shield = median_ms(lambda: shielded.act(live), args.repeats, warmup=3)
        rows.append({"num_uavs": n, "policy_ms": t_bare, "policy_shield_ms": t_shield,
                     "shield_ms_per_uav": (t_shield - t_bare) / n, "ratio": t_shield / t_bare})
        print(f"N={n:2d}: policy {t_bare:6.2f} ms, policy + shield {t_shield:6.2f} ms "
              f"({(t_shield - t_bare) / n:.2f} ms/UAV for the shield, x{t_shield / t_bare:.2f})", flush=True)
    emit({"date": today(), "machine": machine(), "latency": rows}, args.json)


if __name__ == "__main__":
    main()
