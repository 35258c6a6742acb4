"""Score one controller on one validation set, as the campaign's tables do, and append a row to a CSV.

usage: python policies/pretrained/campaign/score_set.py SPEC SCENARIO FIRST-LAST LABEL OUT.csv [--workers 2]

Full physics, the scenario's N, one episode per seed (``harness.evaluate``). The row: mean tracking and
formation error, UAVs lost (not alive at the end), strays (lost UAVs whose last position is more than 5 m
outside the field area: the ones that flew off rather than crashed) and the seeds with a loss. A campaign
tool (``uav-formation eval`` has no stray count); it goes with this folder when the run ships.
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np

from gym_uav_formation.envs.formation_tracking import CONTACT_KINDS
from gym_uav_formation.harness.commands import parse_seeds
from gym_uav_formation.harness.evaluate import EvalConfig, evaluate

STRAY_MARGIN_M = 5.0


def outside_distance(positions: np.ndarray, area: tuple[float, float, float, float]) -> np.ndarray:
    """Horizontal distance of each (N, 3) position outside the ``(xmin, ymin, xmax, ymax)`` area, 0 inside."""
    xmin, ymin, xmax, ymax = area
    x, y = positions[:, 0], positions[:, 1]
    dx = np.maximum.reduce([xmin - x, x - xmax, np.zeros_like(x)])
    dy = np.maximum.reduce([ymin - y, y - ymax, np.zeros_like(y)])
    return np.hypot(dx, dy)


def score(results: list[dict]) -> dict:
    lost = strays = uavs = 0
    tracking, formation, seeds = [], [], []
    for r in results:
        m, n = r["metrics"], r["num_uavs"]
        k = int(round(n * (1.0 - m["alive_pct"] / 100.0)))
        if k:
            seeds.append(str(r["seed"]))
            far = outside_distance(r["trajectory"]["positions"][-1], r["trajectory"]["area"]) > STRAY_MARGIN_M
            strays += min(k, int(far.sum()))  # a UAV alive at the end is inside the bounds margin
        lost += k
        uavs += n
        tracking.append(m["tracking_error_m"])
        formation.append(m["formation_error_pct"])
    return dict(tracking_error_m=round(float(np.mean(tracking)), 3),
                formation_error_pct=round(float(np.mean(formation)), 2), uavs_lost=lost, uavs=uavs,
                strays=strays, seeds_with_a_loss=" ".join(seeds))


def rule_summary(results: list[dict], num_uavs: int) -> dict:
    """The fields a run's rules compare (``mm1/rules.py``, ``pb26/score.py``): mean and median tracking error,
    UAVs lost, alive at end, mean collision rate, episodes with a contact, the contact ticks by kind (episodes of the
    twenty-seventh session on), formation error, and the per-seed rows."""
    m = [r["metrics"] for r in results]
    tracking = np.array([x["tracking_error_m"] for x in m])
    return {"episodes": len(m), "tracking_mean_m": float(tracking.mean()), "tracking_median_m": float(np.median(tracking)),
            "lost": int(sum(round(num_uavs * (1 - x["alive_pct"] / 100.0)) for x in m)), "uavs": num_uavs * len(m),
            "alive_pct": float(np.mean([x["alive_pct"] for x in m])),
            "collision_rate_pct": float(np.mean([x["collision_rate_pct"] for x in m])),
            "episodes_with_contact": int(sum(x["any_collision"] > 0 for x in m)),
            **({f"contact_ticks{k}": int(sum(x[f"contact_ticks{k}"] for x in m))
                for k in ("", *(f"_{kind}" for kind in CONTACT_KINDS))} if all("contact_ticks" in x for x in m) else {}),
            "formation_error_pct": float(np.mean([x["formation_error_pct"] for x in m])),
            "per_seed": [{"seed": r["seed"], **{k: r["metrics"][k] for k in ("tracking_error_m", "alive_pct", "collision_rate_pct")}}
                         for r in results]}


def append_row(out: Path, row: dict) -> None:
    """Append ``row`` to the CSV ``out`` (its header first when the file is new) and print it."""
    new = not out.exists()
    with out.open("a", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(row))
        if new:
            w.writeheader()
        w.writerow(row)
    print(row, flush=True)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("spec"), p.add_argument("scenario"), p.add_argument("seeds"), p.add_argument("label")
    p.add_argument("out")
    p.add_argument("--workers", type=int, default=2)
    args = p.parse_args()
    cfg = EvalConfig(scenario=args.scenario, controller=args.spec, seeds=parse_seeds(args.seeds),
                     dynamics="pybullet", workers=args.workers, label=args.label)
    row = dict(checkpoint=args.label, deployment="network + recorded mask", scenario=args.scenario,
               seeds=args.seeds, **score(evaluate(cfg, progress=False)))
    append_row(Path(args.out), row)


if __name__ == "__main__":
    main()
