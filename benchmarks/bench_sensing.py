"""Voxel sensing speed: time per UAV per scan (rays, window and projection), both backends.

Poses are random inside the field at 1-2.5 m altitude with random headings; both backends
scan the same poses in the same run. Figures are medians over ``--repeats`` scans.

Usage: python benchmarks/bench_sensing.py [--repeats 15] [--json out.json]
"""

from __future__ import annotations

import argparse

import numpy as np
from _common import emit, machine, median_ms, today

from gym_uav_formation.sensing import SensorConfig, VoxelSensor
from gym_uav_formation.sim import World

GOAL_MS_PER_UAV = 1.0


def time_scan(sensor: VoxelSensor, world: World, pos, heading, repeats: int) -> float:
    return median_ms(lambda: sensor.scan_at(pos, heading, field=world.obstacles, client=world.client_id), repeats)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--pybullet-repeats", type=int, default=3)
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    analytic, bullet = VoxelSensor(SensorConfig()), VoxelSensor(SensorConfig(backend="pybullet"))
    rows = []
    cases = [(6, 50), (6, 75), (6, 100), (1, 100), (16, 100), (64, 100)]
    for n, k in cases:
        with World(n, obstacles=k, seed=0) as world:
            rng = np.random.default_rng(n * 1000 + k)
            pos = np.column_stack([rng.uniform(10, 90, n), rng.uniform(-15, 15, n), rng.uniform(1.0, 2.5, n)])
            heading = rng.uniform(-np.pi, np.pi, n)
            time_scan(analytic, world, pos, heading, 2)  # warm-up
            a = time_scan(analytic, world, pos, heading, args.repeats)
            b = time_scan(bullet, world, pos, heading, args.pybullet_repeats)
        row = {"num_uavs": n, "cylinders": k, "analytic_ms_per_scan": a, "analytic_ms_per_uav": a / n,
               "pybullet_ms_per_scan": b, "pybullet_ms_per_uav": b / n, "speedup": b / a}
        rows.append(row)
        print(f"N={n:3d} K={k:3d}  analytic {a:7.2f} ms/scan {a / n:6.3f} ms/UAV | pybullet {b:8.1f} ms/scan "
              f"{b / n:6.2f} ms/UAV | analytic {b / a:5.1f}x faster", flush=True)
    out = {"date": today(), "machine": machine(),
           "goal_ms_per_uav": GOAL_MS_PER_UAV, "rows": rows}
    emit(out, args.json)


if __name__ == "__main__":
    main()
