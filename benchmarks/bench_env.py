"""Environment speed: env-steps/s, agent-steps/s and real-time factor, one process.

``paper-medium`` with sensing on (analytic backend), in both dynamics modes, at N = 6, 16 and 64,
0.5 s decision period, random actions from a fixed seed. Medians over ``--repeats`` runs of
``--steps`` steps each (episodes reset as needed; resets are not timed). Peak RSS of a process
that runs N = 16 is measured in a child process so other sizes do not inflate it.

Usage: python benchmarks/bench_env.py [--repeats 5] [--steps 40] [--json out.json]
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import time

import numpy as np
from _common import emit, machine, today

from gym_uav_formation.envs import FormationTrackingEnv

GOALS = {("pybullet", 6): 60.0, ("kinematic", 6): 150.0}  # env-steps/s for N = 6, sensing on


def run(env: FormationTrackingEnv, steps: int, rng: np.random.Generator) -> float:
    """Seconds per env step (median-free: one timed block of ``steps`` steps)."""
    if not env.agents:
        env.reset()
    elapsed = 0.0
    for _ in range(steps):
        if not env.agents:
            env.reset()
        acts = {a: {"primitive": int(rng.integers(15)), "refine": rng.uniform(-0.5, 0.5, 9).astype(np.float32)} for a in env.agents}
        t0 = time.perf_counter()
        env.step(acts)
        elapsed += time.perf_counter() - t0
    return elapsed / steps


def peak_rss_mb(n: int, steps: int) -> float:
    here = os.path.dirname(os.path.abspath(__file__))  # so the child finds bench_env and _common from any cwd
    code = (f"import sys; sys.path.insert(0, {here!r})\n"
            f"import numpy as np, resource; from bench_env import run; from gym_uav_formation.envs import FormationTrackingEnv\n"
            f"env = FormationTrackingEnv('paper-medium', num_uavs={n}); env.reset(seed=0)\n"
            f"run(env, {steps}, np.random.default_rng(0)); print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return int(out.stdout.strip().splitlines()[-1]) / 1024.0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--steps", type=int, default=40)
    ap.add_argument("--sizes", default="6,16,64")
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    rows = []
    for n in [int(s) for s in args.sizes.split(",")]:
        envs = {mode: FormationTrackingEnv("paper-medium", num_uavs=n, dynamics=mode) for mode in ("pybullet", "kinematic")}
        for env in envs.values():
            env.reset(seed=0)
            run(env, 3, np.random.default_rng(1))  # warm-up
        times = {mode: [] for mode in envs}
        for r in range(args.repeats):  # interleaved so noise hits both modes alike
            for mode, env in envs.items():
                times[mode].append(run(env, args.steps, np.random.default_rng(r)))
        for mode, env in envs.items():
            sec = statistics.median(times[mode])
            row = {"num_uavs": n, "dynamics": mode, "ms_per_step": 1e3 * sec, "env_steps_per_s": 1 / sec,
                   "agent_steps_per_s": n / sec, "real_time_factor": env.decision_period / sec}
            goal = GOALS.get((mode, n))
            if goal:
                row["goal_env_steps_per_s"] = goal
            rows.append(row)
            print(f"N={n:3d} {mode:9s} {row['ms_per_step']:7.2f} ms/step  {row['env_steps_per_s']:6.1f} env-steps/s  "
                  f"{row['agent_steps_per_s']:7.1f} agent-steps/s  {row['real_time_factor']:5.1f}x real time", flush=True)
            env.close()
    rss = peak_rss_mb(16, args.steps)
    print(f"peak RSS, N=16 pybullet process: {rss:.0f} MB", flush=True)
    out = {"date": today(), "machine": machine(),
           "rows": rows, "peak_rss_mb_n16": rss}
    emit(out, args.json)


if __name__ == "__main__":
    main()
