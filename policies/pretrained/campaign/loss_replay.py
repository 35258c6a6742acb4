"""Replay the episodes of a validation set that lost a UAV and say what each lost UAV hit, and how boxed in it was.

usage: python policies/pretrained/campaign/loss_replay.py SPEC SCENARIO SEEDS OUT.csv

``SEEDS`` is a range or list (``2400-2499`` or ``2403,2417``): give a set's ``seeds_with_a_loss`` (score_set.py's
column) to replay only those. The episodes are the evaluation's (full physics, one torch thread, the policy's
recorded mask). One CSV row per lost UAV:

- ``cause``: ``uav`` (in contact with another UAV within 0.3 m), ``cylinder`` (another contact counted as a
  collision), ``ground`` (a contact that is not a collision), ``bounds`` (no contact: it left the allowed box);
- ``speed``: its speed at the decision before the loss [m/s];
- ``allowed_last``: the number of primitives its mask allowed at each of its last 8 decisions, oldest first;
- ``empty_before``: for how many decisions in a row up to the loss its mask had no clear primitive (only the
  fallback; 0: not at the last one), i.e. how long the UAV had been boxed in;
- ``chosen_allowed_last``: whether its chosen primitive was clear (not a fallback) at each of those decisions.

A campaign tool, beside score_set.py; it goes with this folder when the run ships.
"""

from __future__ import annotations

import argparse
from collections import defaultdict, deque
from pathlib import Path

import numpy as np
import torch

from gym_uav_formation.action_mask import primitive_clearances
from gym_uav_formation.controllers import make_controller
from gym_uav_formation.envs import FormationTrackingEnv
from gym_uav_formation.harness.commands import parse_seeds
from score_set import append_row  # the sibling script (this folder is the script's path)

HISTORY = 8
UAV_CONTACT_M = 0.3


def replay(spec: str, scenario: str, seed: int) -> list[dict]:
    env = FormationTrackingEnv(scenario, dynamics="pybullet", max_steps=400)  # as harness.EvalConfig
    ctrl = make_controller(spec)
    rows = []
    try:
        obs, _ = env.reset(seed=seed)
        ctrl.reset({"env": env, "num_uavs": env.num_uavs, "agents": list(env.agents), "scenario": scenario,
                    "seed": seed, "dynamics": "pybullet"})
        mask_kwargs = {**env.mask_kwargs, "config": ctrl.mask_config or env.mask_kwargs.get("config")}
        hist = defaultdict(lambda: deque(maxlen=HISTORY))
        while env.agents:
            live = {a: obs[a] for a in env.agents}
            agents = list(live)
            clear = primitive_clearances(np.stack([live[a]["self"][:3] for a in agents]),
                                         np.stack([live[a]["voxels"] for a in agents]),
                                         np.stack([live[a]["nodes"] for a in agents]),
                                         np.stack([live[a]["mask"] for a in agents]), **mask_kwargs)
            actions = ctrl.act(live)
            for j, a in enumerate(agents):
                k = int(actions[a]["primitive"])
                speed = float(np.linalg.norm(live[a]["self"][:3]))
                hist[a].append((int((clear[j] > 0).sum()), bool(clear[j, k] > 0), speed))
            pos_before = env.world.state.pos.copy()
            obs, _, term, _, infos = env.step(actions)
            for a in agents:
                if not infos[a]["crashed"]:
                    continue
                i = env.agent_index[a]
                others = np.delete(env.world.state.pos, i, axis=0)
                near_uav = np.min(np.linalg.norm(others - env.world.state.pos[i], axis=1)) if len(others) else np.inf
                near_uav = min(near_uav, np.min(np.linalg.norm(np.delete(pos_before, i, axis=0) - pos_before[i], axis=1)))
                if infos[a]["collision"]:
                    cause = "uav" if near_uav < UAV_CONTACT_M else "cylinder"
                else:
                    cause = "ground" if infos[a]["contact"] else "bounds"
                h = list(hist[a])
                empty = [n == 0 for n, _, _ in h]
                first_empty = next((len(h) - t for t, e in enumerate(empty) if e and all(empty[t:])), 0)
                rows.append(dict(controller=spec, scenario=scenario, seed=seed, uav=i, decision=env.steps, cause=cause,
                                 speed=round(h[-1][2], 2), allowed_last=" ".join(str(n) for n, _, _ in h),
                                 empty_before=first_empty,
                                 chosen_allowed_last=" ".join("1" if c else "0" for _, c, _ in h)))
    finally:
        env.close()
    return rows


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("spec"), p.add_argument("scenario"), p.add_argument("seeds"), p.add_argument("out")
    args = p.parse_args()
    torch.set_num_threads(1)  # as harness.evaluate's workers: the same episodes
    for seed in parse_seeds(args.seeds.replace(" ", ",")):  # score_set.py's space-separated loss seeds too
        for row in replay(args.spec, args.scenario, seed):
            append_row(Path(args.out), row)


if __name__ == "__main__":
    main()
