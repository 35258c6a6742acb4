"""Writes ``mask_observation.npz``: one agent's observation with a partly closed ``primitive_mask``.

    python tests/data/make_mask_fixture.py

Kinematic paper-high, seed 100 (a validation seed), every UAV flying primitive 7 (straight ahead) at
its nominal refinement until some UAV's mask closes at least one primitive and keeps one open. The
test recomputes the mask from the saved observation in a process that builds no env.
"""

from pathlib import Path

import numpy as np

from gym_uav_formation.envs import FormationTrackingEnv

OUT = Path(__file__).with_name("mask_observation.npz")


def main() -> None:
    env = FormationTrackingEnv("paper-high", num_uavs=6, dynamics="kinematic", max_steps=200)
    obs, _ = env.reset(seed=100)
    refine = np.zeros(9, np.float32)
    refine[3] = 0.2  # 1.5 m/s ahead
    for _ in range(200):
        for agent, o in obs.items():
            m = o["primitive_mask"]
            if 0 < m.sum() < len(m) - 2:
                np.savez_compressed(OUT, agent=agent, **{k: v for k, v in o.items()})
                print(f"wrote {OUT} ({agent} at step {env.steps}: mask {m.tolist()})")
                return
        obs, *_ = env.step({a: {"primitive": 7, "refine": refine} for a in env.agents})
        if not env.agents:
            break
    raise SystemExit("no partly closed mask found")


if __name__ == "__main__":
    main()
