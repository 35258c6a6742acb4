"""Score one controller spec (``mappo`` or a MAPPO ``.zip``) on one validation set, for a run's rules.

usage: python policies/pretrained/campaign/pb26/score.py SPEC SCENARIO FIRST-LAST N OUT.json

Full physics, one episode per seed (``harness.evaluate``, two workers); a zip flies with the mask and size cue it
recorded. Prints and saves the mean and median tracking error, UAVs lost, the mean collision rate and the
episodes with a contact (``score_set.rule_summary``).
"""

from __future__ import annotations

import json
import sys

from gym_uav_formation.harness.commands import parse_seeds
from gym_uav_formation.harness.evaluate import EvalConfig, evaluate
from policies.pretrained.campaign.score_set import rule_summary


def main() -> None:
    spec, scenario, seeds, n, out = sys.argv[1], sys.argv[2], parse_seeds(sys.argv[3]), int(sys.argv[4]), sys.argv[5]
    res = evaluate(EvalConfig(scenario, controller=spec, seeds=seeds, num_uavs=n, workers=2), progress=False)
    row = {"spec": spec, "scenario": scenario, "seeds": f"{seeds[0]}-{seeds[-1]}", "num_uavs": n,
           "env_kwargs": res[0]["env_kwargs"], **rule_summary(res, n)}
    json.dump(row, open(out, "w"), indent=1)
    print({k: v for k, v in row.items() if k != "per_seed"}, flush=True)


if __name__ == "__main__":
    main()
