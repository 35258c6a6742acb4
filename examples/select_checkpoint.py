"""Score a training run's checkpoints on validation seeds and pick the best one (never on test seeds).

    python examples/select_checkpoint.py --run runs/campaign/pb3 --seeds 100-104 --dynamics pybullet

Every ``<run>/checkpoints/mappo_<steps>_steps.zip`` (every ``--every``-th) is flown as the deployed
controller (deterministic, with the primitive mask) on ``--scenario`` with each validation seed;
one row per checkpoint goes to ``<run>/validation.csv``. The file is appended to and checkpoints
already in it are skipped, so the scoring can run in chunks beside a long training. The best row by
``score`` (:func:`score`: survival first, then tracking, then contacts) is printed.
"""

from __future__ import annotations

import csv
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from _config import config_parser

from gym_uav_formation.harness import EvalConfig, evaluate
from gym_uav_formation.harness.commands import parse_seeds

KEYS = ("tracking_error_m", "formation_error_pct", "collision_rate_pct", "alive_pct", "path_ratio")
STEPS = re.compile(r"mappo_(\d+)_steps\.zip$")


@dataclass
class Config:
    run: str = "runs/campaign/pb3"
    seeds: str = "100-104"  # validation seeds only (100 and up)
    scenario: str = "paper-medium"
    dynamics: str = "pybullet"
    every: int = 1  # score every n-th checkpoint
    since: int = 0  # skip checkpoints before this many agent-steps
    workers: int = 2


def score(row: dict) -> float:
    """Lower is better: the tracking error (m) plus 0.1 m per percent of UAVs lost and per 0.01 % of collision time.

    Losing a UAV of six (16.7 %) costs 1.7 m: survival first, then tracking, then contacts.
    """
    return float(row["tracking_error_m"]) + 0.1 * (100.0 - float(row["alive_pct"])) + 10.0 * float(row["collision_rate_pct"])


def checkpoints(run: Path) -> list[tuple[int, Path]]:
    found = [(int(m.group(1)), p) for p in (run / "checkpoints").glob("mappo_*_steps.zip") if (m := STEPS.search(p.name))]
    return sorted(found)


def main(cfg: Config) -> list[dict]:
    run = Path(cfg.run)
    seeds = parse_seeds(cfg.seeds)
    if min(seeds) < 100:
        raise SystemExit("select on validation seeds (100 and up) only; test seeds 0-9 are for the final report")
    out = run / "validation.csv"
    done = {int(r["agent_steps"]) for r in csv.DictReader(out.open())} if out.is_file() else set()
    todo = [(s, p) for i, (s, p) in enumerate(checkpoints(run)) if s >= cfg.since and i % cfg.every == 0 and s not in done]
    fields = ["agent_steps", "checkpoint", "scenario", "dynamics", "seeds", *KEYS, "score"]
    for steps, path in todo:
        res = evaluate(EvalConfig(scenario=cfg.scenario, controller=str(path), seeds=seeds, dynamics=cfg.dynamics,
                                  workers=cfg.workers, label=path.stem), progress=False)
        row = {"agent_steps": steps, "checkpoint": str(path), "scenario": cfg.scenario, "dynamics": cfg.dynamics,
               "seeds": cfg.seeds, **{k: float(np.mean([r["metrics"][k] for r in res])) for k in KEYS}}
        row["score"] = score(row)
        new = not out.is_file()
        with out.open("a", newline="") as f:
            w = csv.DictWriter(f, fieldnames=fields)
            if new:
                w.writeheader()
            w.writerow(row)
        print(" ".join(f"{k}={row[k]:.4g}" if isinstance(row[k], float) else f"{k}={row[k]}" for k in ("agent_steps", *KEYS, "score")),
              flush=True)
    rows = list(csv.DictReader(out.open())) if out.is_file() else []
    if rows:
        best = min(rows, key=lambda r: float(r["score"]))
        print(f"best on {best['seeds']}: {best['checkpoint']} (score {float(best['score']):.3f})")
    return rows


if __name__ == "__main__":
    main(Config(**vars(config_parser(Config, __doc__.splitlines()[0]).parse_args())))
