"""Decision cost of the classical baselines: one ``act`` for the whole swarm, paper-medium.

Most of it is the PrimitiveMapper's search (150 candidate plans per UAV through the env's own
planner); fly-at-target, which does no search, is the reference in the same run.

Usage: python benchmarks/bench_baselines.py [--decisions 25] [--num-uavs 6] [--json out.json]
"""

from __future__ import annotations

import argparse
import time

from _common import emit, machine, today

from gym_uav_formation.baselines import FlyAtTargetController, IAPFController, LeaderFollowerController, VRBController
from gym_uav_formation.envs import FormationTrackingEnv

CONTROLLERS = {"iapf": IAPFController, "vrb": VRBController, "leader": LeaderFollowerController,
               "fly-at-target": FlyAtTargetController}


def decision_ms(cls, num_uavs: int, decisions: int, warmup: int = 5) -> float:
    """Median ms of ``act`` along one kinematic episode (the env step itself is not timed)."""
    import statistics

    env = FormationTrackingEnv("paper-medium", num_uavs=num_uavs, dynamics="kinematic", sensing=None)
    obs, _ = env.reset(seed=0)
    ctrl = cls()
    ctrl.reset({"env": env})
    times = []
    for _ in range(warmup + decisions):
        t0 = time.perf_counter()
        actions = ctrl.act(obs)
        times.append(time.perf_counter() - t0)
        obs, *_ = env.step(actions)
    env.close()
    return 1e3 * statistics.median(times[warmup:])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--decisions", type=int, default=25)
    ap.add_argument("--num-uavs", type=int, default=6)
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    rows = []
    for name, cls in CONTROLLERS.items():
        ms = decision_ms(cls, args.num_uavs, args.decisions)
        rows.append({"controller": name, "num_uavs": args.num_uavs, "ms_per_decision": ms})
        print(f"{name:14s} {ms:7.2f} ms per decision ({args.num_uavs} UAVs)", flush=True)
    emit({"date": today(), "machine": machine(), "rows": rows}, args.json)


if __name__ == "__main__":
    main()
