"""Score the shipped controller with a given mask margin on one validation set (the `mm1` rules).

usage: python policies/pretrained/campaign/mm1/rules.py MARGIN SCENARIO FIRST-LAST N OUT.json

Full physics, one episode per seed (``harness.evaluate``, two workers), the shipped zip with its recorded
``MaskConfig`` but ``margin=MARGIN`` (0.3 is the shipped controller itself). Prints and saves the mean
tracking error, the median, UAVs lost, the mean collision rate and the episodes with a contact.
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
    margin, scenario, seeds, n, out = float(sys.argv[1]), sys.argv[2], parse_seeds(sys.argv[3]), int(sys.argv[4]), sys.argv[5]
    mask = dataclasses.replace(load_pretrained().mask_config, margin=margin)
    cfg = EvalConfig(scenario, controller="mappo", seeds=seeds, num_uavs=n, workers=2,
                     controller_kwargs={"mask_config": mask}, label=f"mappo margin {margin}")
    row = {"margin": margin, "scenario": scenario, "seeds": f"{seeds[0]}-{seeds[-1]}", "num_uavs": n,
           **rule_summary(evaluate(cfg, progress=False), n)}
    json.dump(row, open(out, "w"), indent=1)
    print({k: v for k, v in row.items() if k != "per_seed"})


if __name__ == "__main__":
    main()
