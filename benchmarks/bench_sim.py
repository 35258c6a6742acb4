"""Simulator speed: real-time factor with the controller engaged, and reset time.

Real-time factor = simulated seconds / wall seconds, one process, 240 Hz physics, 48 Hz
control, 100 cylinders. Each figure is the median of ``--repeats`` runs. For a side-by-side
reference in the same run, ``peer_style`` re-implements the structure FACTS.md measured in
gym-pybullet-drones: per-drone Python control, four rotor forces plus a yaw torque per drone
and a state read per drone at every physics step.

Usage: python benchmarks/bench_sim.py [--repeats 5] [--seconds 5] [--json out.json]
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time

import numpy as np
from _common import emit, median_ms
import pybullet as p

from gym_uav_formation.sim import World
from gym_uav_formation.sim.control import SwarmController

PEER_FIGURES = {6: 7.3, 16: 2.7}  # gym-pybullet-drones on this machine (FACTS.md)


def reference(start: np.ndarray, t: float) -> np.ndarray:
    return start + np.array([0.5 * t, 0.5 * np.sin(t), 0.1 * np.sin(0.5 * t)])


def rtf(world: World, seconds: float) -> float:
    world.reset(seed=0)
    start = world.state.pos
    steps = int(seconds * world.ctrl_hz)
    t0 = time.perf_counter()
    for k in range(steps):
        world.step(reference(start, k * world.ctrl_dt))
    return steps * world.ctrl_dt / (time.perf_counter() - t0)


def rtf_peer_style(world: World, seconds: float) -> float:
    """Per-drone objects and calls: one controller per drone, 4 forces + 1 torque per step."""
    world.reset(seed=0)
    c, params = world.client_id, world.params
    ctrls = [SwarmController(params, 1, world.ctrl_dt) for _ in world.uav_ids]
    start = world.state.pos
    steps = int(seconds * world.ctrl_hz)
    rotor_pos = [[x, y, 0.0] for x, y in params.rotor_xy]
    t0 = time.perf_counter()
    for k in range(steps):
        ref = reference(start, k * world.ctrl_dt)
        rpms = []
        for i, b in enumerate(world.uav_ids):
            pos, quat = p.getBasePositionAndOrientation(b, physicsClientId=c)
            vel, ang = p.getBaseVelocity(b, physicsClientId=c)
            rpms.append(ctrls[i](np.array([pos]), np.array([quat]), np.array([vel]), np.array([ang]),
                                 ref[i:i + 1], np.zeros((1, 3)), np.zeros((1, 3)), np.zeros(1))[0])
        for _ in range(world.substeps):
            for i, b in enumerate(world.uav_ids):
                p.getBasePositionAndOrientation(b, physicsClientId=c)
                p.getBaseVelocity(b, physicsClientId=c)
                w2 = rpms[i] ** 2
                for r in range(4):
                    p.applyExternalForce(b, -1, [0, 0, params.kf * w2[r]], rotor_pos[r], p.LINK_FRAME, physicsClientId=c)
                tz = float(-(params.rotor_spin * params.km * w2).sum())
                p.applyExternalTorque(b, -1, [0, 0, tz], p.LINK_FRAME, physicsClientId=c)
            p.stepSimulation(physicsClientId=c)
    return steps * world.ctrl_dt / (time.perf_counter() - t0)


def reset_ms(world: World, count: int) -> float:
    seeds = iter(range(count))
    return median_ms(lambda: world.reset(seed=next(seeds)), count)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--seconds", type=float, default=5.0, help="simulated seconds per run")
    ap.add_argument("--sizes", default="1,6,16,64")
    ap.add_argument("--json", default=None, help="also write the results here")
    args = ap.parse_args()
    sizes = [int(s) for s in args.sizes.split(",")]
    results = {"machine": f"{platform.node()} {platform.processor() or platform.machine()} python {platform.python_version()}",
               "date": time.strftime("%Y-%m-%d"), "repeats": args.repeats, "rtf": [], "reset_ms": []}
    for n in sizes:
        worlds = {mode: World(n, obstacles="high", dynamics=mode, seed=0) for mode in ("pybullet", "kinematic")}
        row = {"num_uavs": n}
        runs = {"pybullet": [], "kinematic": [], "peer_style": []}
        for mode, w in worlds.items():  # warm-up run, discarded (first-touch and cache effects)
            rtf(w, 1.0)
        for _ in range(args.repeats):  # interleaved, so noise hits all variants alike
            runs["pybullet"].append(rtf(worlds["pybullet"], args.seconds))
            runs["kinematic"].append(rtf(worlds["kinematic"], args.seconds))
            runs["peer_style"].append(rtf_peer_style(worlds["pybullet"], args.seconds))
        for k, v in runs.items():
            row[k] = statistics.median(v)
        row["speedup_vs_peer_style"] = row["pybullet"] / row["peer_style"]
        if n in PEER_FIGURES:
            row["ratio_vs_gym_pybullet_drones_figure"] = row["pybullet"] / PEER_FIGURES[n]
        results["rtf"].append(row)
        print(f"N={n:3d}  pybullet {row['pybullet']:7.1f}x  kinematic {row['kinematic']:7.1f}x  "
              f"peer-style {row['peer_style']:6.1f}x  (ours/peer-style {row['speedup_vs_peer_style']:.1f})", flush=True)
        if n in (6, 16):
            resets = [reset_ms(worlds["pybullet"], 20) for _ in range(args.repeats)]
            fixed = World(n, obstacles=worlds["pybullet"].obstacles, seed=0)
            fixed_resets = [reset_ms(fixed, 20) for _ in range(args.repeats)]
            fixed.close()
            results["reset_ms"].append({"num_uavs": n, "new_random_field": statistics.median(resets),
                                        "fixed_field": statistics.median(fixed_resets)})
            print(f"N={n:3d}  reset {statistics.median(resets):.2f} ms (new 100-cylinder field), "
                  f"{statistics.median(fixed_resets):.2f} ms (fixed field)", flush=True)
        for w in worlds.values():
            w.close()
    emit(results, args.json)


if __name__ == "__main__":
    main()
