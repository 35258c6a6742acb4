"""The `pm1` selection counts (`preregistration.md`) of contact-diagnostic files (`mm1/contact_diagnostic.py`).

usage: python policies/pretrained/campaign/pm1/select.py CANDIDATE.json [SHIPPED.json ...]

Prints the candidate's mean tracking error, UAVs lost, contact ticks, episodes with a contact, mean collision rate
and boxed-in decisions, and the same for the SHIPPED files where given (the same seeds). The shipped controller's
counts over paper-high 4300-4699 are in the campaign README's twenty-sixth and twenty-seventh sections: 0.230 m,
1 lost, 250 contact ticks, 34 episodes with a contact.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

def counts(episodes: list[dict], num_uavs: int = 6) -> dict:
    return {"episodes": len(episodes), "tracking_mean_m": float(np.mean([e["tracking"] for e in episodes])),
            "lost": int(sum(round(num_uavs * (1 - e["alive"] / 100.0)) for e in episodes)),
            "contact_ticks": int(sum(e["counts"]["any"] for e in episodes)),
            "episodes_with_contact": int(sum(e["counts"]["any"] > 0 for e in episodes)),
            "collision_rate_pct": float(np.mean([e["col"] for e in episodes])),
            "boxed_decisions": int(sum(e.get("nboxed", 0) for e in episodes))}


def main() -> None:
    cand = json.loads(Path(sys.argv[1]).read_text())
    if len(sys.argv) > 2:
        ship = [e for f in sys.argv[2:] for e in json.loads(Path(f).read_text())]
        print("shipped ", counts(ship))
    print("candidate", counts(cand))


if __name__ == "__main__":
    main()
