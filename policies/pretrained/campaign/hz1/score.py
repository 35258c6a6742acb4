"""Score the shipped controller, or it with fields of its mask replaced, on one validation set (hz1's rules).

usage: python policies/pretrained/campaign/hz1/score.py SCENARIO FIRST-LAST OUT.json ['{"horizon": 1.5}']

Full physics, N = 6, one episode per seed (``harness.evaluate``, two workers). The JSON replaces fields of the
shipped checkpoint's recorded ``MaskConfig`` (the deployed mask; the brake stays). Prints and saves
``score_set.rule_summary``: tracking, UAVs lost, collision rate, contact ticks by kind, formation error.
"""

from __future__ import annotations

import dataclasses
import json
import sys

from gym_uav_formation.harness.commands import parse_seeds
from gym_uav_formation.harness.evaluate import EvalConfig, evaluate
from policies.controllers import load_pretrained
from policies.pretrained.campaign.score_set import rule_summary


def main() -> None:
    scenario, seeds, out = sys.argv[1], parse_seeds(sys.argv[2]), sys.argv[3]
    fields = json.loads(sys.argv[4]) if len(sys.argv) > 4 else {}
    kwargs = {}
    if fields:
        kwargs["mask_config"] = dataclasses.replace(load_pretrained().mask_config, **fields)
    res = evaluate(EvalConfig(scenario, controller="mappo", seeds=seeds, num_uavs=6, workers=2, controller_kwargs=kwargs),
                   progress=False)
    row = {"controller": "mappo", "mask_fields": fields, "scenario": scenario, "seeds": f"{seeds[0]}-{seeds[-1]}",
           "num_uavs": 6, **rule_summary(res, 6)}
    json.dump(row, open(out, "w"), indent=1)
    print({k: v for k, v in row.items() if k != "per_seed"}, flush=True)


if __name__ == "__main__":
    main()
