"""Cost of the env's planning call: ``plan_primitives`` for the N UAVs of one decision.

The workload is what users run: the states and actions of an IAPF episode on paper-medium
(kinematic, N = 6), recorded once and then re-planned ``--repeats`` times. ``--timing`` picks the
env's segment-timing rule. To compare against another checkout (the rule before a change), run the
same script with ``PYTHONPATH=<that checkout>``: a tree without ``segment_timing`` plans as its env did.

Usage: python benchmarks/bench_planning.py [--timing mean-speed] [--decisions 40] [--repeats 20] [--json out.json]
"""

from __future__ import annotations

import argparse
import statistics
import time

from _common import emit, machine, today

import gym_uav_formation
from gym_uav_formation.baselines import IAPFController
from gym_uav_formation.envs import FormationTrackingEnv
from gym_uav_formation.planning import plan_primitives


def record(num_uavs: int, decisions: int, timing: str | None) -> tuple[FormationTrackingEnv, list[tuple]]:
    """(env, [(pos, vel, acc, index, refine, heading), ...]) along one IAPF episode."""
    kw = {} if timing is None else {"segment_timing": timing}
    env = FormationTrackingEnv("paper-medium", num_uavs=num_uavs, dynamics="kinematic", sensing=None, **kw)
    obs, _ = env.reset(seed=0)
    ctrl = IAPFController()
    ctrl.reset({"env": env})
    calls = []
    for _ in range(decisions):
        actions = ctrl.act(obs)
        index, refine = env._parse_actions(actions)
        s = env.world.state
        calls.append((s.pos.copy(), s.vel.copy(), env.last_acceleration, index, refine, env.headings()))
        obs, *_ = env.step(actions)
        if not env.agents:
            break
    return env, calls


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--timing", default="mean-speed", help="mean-speed | nominal (ignored by a tree without the option)")
    ap.add_argument("--num-uavs", type=int, default=6)
    ap.add_argument("--decisions", type=int, default=40)
    ap.add_argument("--repeats", type=int, default=20)
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    has_timing = "segment_timing" in FormationTrackingEnv.__init__.__code__.co_varnames
    env, calls = record(args.num_uavs, args.decisions, args.timing if has_timing else None)
    kw = env.planner_kwargs if has_timing else {"library": env.library}
    per_call = []
    for _ in range(args.repeats):
        for pos, vel, acc, index, refine, heading in calls:
            t0 = time.perf_counter()
            plan_primitives(pos, vel, acc, index, refine, heading, env.world.params, **kw)
            per_call.append(time.perf_counter() - t0)
    env.close()
    us = 1e6 * statistics.median(per_call)
    rule = args.timing if has_timing else "nominal (tree without segment_timing)"
    print(f"plan_primitives, {args.num_uavs} UAVs, timing {rule}: median {us:.0f} us per call "
          f"({len(calls)} decisions x {args.repeats})  [{gym_uav_formation.__file__}]", flush=True)
    emit({"date": today(), "machine": machine(), "timing": rule, "num_uavs": args.num_uavs, "us_per_call": us}, args.json)


if __name__ == "__main__":
    main()
