"""The shipped checkpoint's whole MAPPO history as one Fig. 5 curve, and its data as one CSV.

usage: python policies/pretrained/campaign/lineage_curve.py [--csv OUT.csv] [--png OUT.png]

The shipped weights come from a lineage of PPO runs with DAgger fits between them (this folder's README).
The PPO runs restarted their step counters at warm starts, so each run's SB3 progress rows are placed after
the PPO agent-steps of the runs before it; DAgger samples are not counted as agent-steps. Each row keeps its
run's own counter (``run_agent_steps``) beside the lineage's (``time/total_timesteps``), so the plot can be
redrawn from the CSV alone with ``train_mappo.plot_curve``.
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[2]
sys.path.insert(0, str(ROOT / "examples"))
from train_mappo import plot_curve  # noqa: E402

PB12_END = 550_044  # pb12's last step: pb15 was warm-started (--init) from its DAgger refit and counted from 0
# (label, scenario, progress CSVs in order, lineage steps before the run's own counter); oldest first. The
# DAgger stages (dg1-dg26 between pb12 and pb15, dg45 between pb15 and pb17) fitted on teacher labels and took
# no PPO agent-steps; pb17 resumed pb15's counter from dg45.
STAGES = [
    ("pb8-pb12", "paper-medium", ["progress.csv", "progress-00150012.csv", "progress-00200016.csv"], 0),
    ("DAgger, then pb15", "paper-high", ["pb15/progress.csv", "pb15/progress-00350028.csv", "pb15/progress-00700056.csv"],
     PB12_END),
    ("dg45, then pb17", "paper-high", ["pb17/progress-01203864.csv", "pb17/progress-01701528.csv",
                                       "pb17/progress-02002584.csv"], PB12_END),
]
COLUMNS = ["stage", "scenario", "time/total_timesteps", "run_agent_steps", "rollout/ep_rew_mean",
           "rollout/collision_rate_pct", "rollout/tracking_error_m", "rollout/alive_pct", "rollout/formation_error_pct"]


def lineage_rows(stages=STAGES, folder: Path = HERE) -> tuple[list[dict], list[tuple[float, str]]]:
    """Every stage's progress rows on one agent-step axis, and the (start, label) of each stage."""
    rows: list[dict] = []
    marks: list[tuple[float, str]] = []
    for label, scenario, files, shift in stages:
        stage = [r for f in files for r in csv.DictReader((folder / f).open()) if r.get("time/total_timesteps")]
        stage.sort(key=lambda r: float(r["time/total_timesteps"]))
        marks.append((shift + float(stage[0]["time/total_timesteps"]), label))
        for r in stage:
            run_steps = float(r["time/total_timesteps"])
            rows.append({**{k: r.get(k, "") for k in COLUMNS[4:]}, "stage": label, "scenario": scenario,
                         "time/total_timesteps": shift + run_steps, "run_agent_steps": run_steps})
    return rows, marks


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--csv", default=str(HERE.parent / "training_progress.csv"))
    ap.add_argument("--png", default=str(HERE.parent / "training_curve.png"))
    args = ap.parse_args()
    rows, marks = lineage_rows()
    with open(args.csv, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS)
        w.writeheader()
        w.writerows(rows)
    plot_curve(rows, Path(args.png), title="the shipped graph MAPPO, its whole PPO lineage (rollouts: the sampled policy under its training mask)",
               marks=marks)
    print(f"{len(rows)} rows, {rows[-1]['time/total_timesteps']:.0f} MAPPO agent-steps: wrote {args.csv} and {args.png}")


if __name__ == "__main__":
    main()
