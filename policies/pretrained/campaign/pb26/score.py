"""Score one controller spec (``mappo`` or a MAPPO ``.zip``) on one validation set, for a run's rules.

usage: python policies/pretrained/campaign/pb26/score.py SPEC SCENARIO FIRST-LAST N OUT.json

Full physics, one episode per seed (``harness.evaluate``, two workers); a zip flies with the mask and size cue it
recorded. Prints and saves the mean and median tracking error, UAVs lost, the mean collision rate and the
episodes with a contact (the fields of ``../mm1/rules.py``).
"""

from __future__ import annotations

import json
import sys

import numpy as np

from gym_uav_formation.harness.commands import parse_seeds
from gym_uav_formation.harness.evaluate import EvalConfig, evaluate


def main() -> None:
    spec, scenario, seeds, n, out = sys.argv[1], sys.argv[2], parse_seeds(sys.argv[3]), int(sys.argv[4]), sys.argv[5]
    res = evaluate(EvalConfig(scenario, controller=spec, seeds=seeds, num_uavs=n, workers=2), progress=False)
    m = [r["metrics"] for r in res]
    tracking = np.array([x["tracking_error_m"] for x in m])
    row = {"spec": spec, "scenario": scenario, "seeds": f"{seeds[0]}-{seeds[-1]}", "num_uavs": n, "episodes": len(m),
           "env_kwargs": res[0]["env_kwargs"], "tracking_mean_m": float(tracking.mean()),
           "tracking_median_m": float(np.median(tracking)),
           "lost": int(sum(round(n * (1 - x["alive_pct"] / 100.0)) for x in m)), "uavs": n * len(m),
           "alive_pct": float(np.mean([x["alive_pct"] for x in m])),
           "collision_rate_pct": float(np.mean([x["collision_rate_pct"] for x in m])),
           "episodes_with_contact": int(sum(x["any_collision"] > 0 for x in m)),
           "formation_error_pct": float(np.mean([x["formation_error_pct"] for x in m])),
           "per_seed": [{"seed": r["seed"], **{k: r["metrics"][k] for k in ("tracking_error_m", "alive_pct", "collision_rate_pct")}}
                        for r in res]}
    json.dump(row, open(out, "w"), indent=1)
    print({k: v for k, v in row.items() if k != "per_seed"}, flush=True)


if __name__ == "__main__":
    main()
