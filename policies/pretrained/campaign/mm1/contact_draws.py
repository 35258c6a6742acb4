"""How likely is Table I's paper-high miss (the shipped controller collides more than VRB on the 10 test seeds)
if, on 400 paired validation episodes, it collides at a quarter of VRB's rate?

usage: python policies/pretrained/campaign/mm1/contact_draws.py [DRAWS]

Reads the per-episode collision rates that this folder already holds (paper-high, N = 6, full physics, seeds
4300-4699, the same seeds for both): the shipped controller's ``sel_ph_4300-4499_shipped.json`` and
``rule2_shipped.json`` (4500-4699), VRB's ``sel_ph_4300-4499_vrb.json`` and ``rule2_vrb_contacts.json``. No episode
is flown. Prints:

- the 400-episode mean collision rates, the episodes with a contact, and a bootstrap interval of the ratio;
- for draws of 10 paired episodes (the size of Table I's test set), how often the shipped controller's mean exceeds
  VRB's, and how often each has no contact at all.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


def paired_rates() -> tuple[np.ndarray, np.ndarray, list[int]]:
    """(shipped, VRB) per-episode collision rates [%] over the same 400 seeds, and the seeds."""
    shipped = json.loads((HERE / "sel_ph_4300-4499_shipped.json").read_text())
    shipped += [{"seed": r["seed"], "col": r["collision_rate_pct"]}
                for r in json.loads((HERE / "rule2_shipped.json").read_text())["per_seed"]]
    vrb = json.loads((HERE / "sel_ph_4300-4499_vrb.json").read_text())
    vrb += json.loads((HERE / "rule2_vrb_contacts.json").read_text())
    seeds = [e["seed"] for e in shipped]
    if seeds != [e["seed"] for e in vrb]:
        raise ValueError("the two controllers' files do not cover the same seeds in the same order")
    return np.array([e["col"] for e in shipped]), np.array([e["col"] for e in vrb]), seeds


def draws(x: np.ndarray, y: np.ndarray, size: int, count: int, rng: np.random.Generator) -> dict:
    """Resample ``size`` paired episodes ``count`` times: how often x's mean exceeds y's, and how often each is 0."""
    idx = rng.integers(0, len(x), (count, size))
    xs, ys = x[idx].mean(axis=1), y[idx].mean(axis=1)
    return {"p_shipped_above_vrb": float((xs > ys).mean()), "p_shipped_none": float((xs == 0).mean()),
            "p_vrb_none": float((ys == 0).mean())}


def main() -> None:
    count = int(sys.argv[1]) if len(sys.argv) > 1 else 200_000
    x, y, seeds = paired_rates()
    rng = np.random.default_rng(0)
    boot = rng.integers(0, len(x), (20_000, len(x)))
    ratio = x[boot].mean(axis=1) / y[boot].mean(axis=1)
    print(f"paper-high {seeds[0]}-{seeds[-1]} ({len(seeds)} paired episodes, N = 6, full physics)")
    print(f"  collision rate: shipped {x.mean():.5f} %, VRB {y.mean():.5f} %; ratio {x.mean() / y.mean():.3f}, "
          f"bootstrap 95 % interval {np.percentile(ratio, 2.5):.3f}-{np.percentile(ratio, 97.5):.3f}")
    print(f"  episodes with a contact: shipped {(x > 0).sum()}, VRB {(y > 0).sum()}")
    d = draws(x, y, 10, count, rng)
    print(f"  {count} draws of 10 paired episodes: shipped above VRB in {100 * d['p_shipped_above_vrb']:.1f} %; "
          f"no contact at all: shipped {100 * d['p_shipped_none']:.1f} %, VRB {100 * d['p_vrb_none']:.1f} %")


if __name__ == "__main__":
    main()
