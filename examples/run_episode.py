"""Play one FormationTracking-v0 episode with a simple slot-pursuit policy; write video and a plot.

    python examples/run_episode.py --scenario paper-low --dynamics pybullet --out outputs

The policy is a *privileged* heuristic for illustration only: it reads each UAV's formation
slot from the env and picks the primitive pointing nearest to it, refined to the right distance
and to the target's velocity. The classical baselines and the plug-in API come with the
evaluation harness.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from gym_uav_formation.envs import FormationTrackingEnv
from gym_uav_formation.envs.recording import run_episode


def parse() -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper-low")
    ap.add_argument("--num-uavs", type=int, default=None)
    ap.add_argument("--dynamics", default="pybullet", choices=("pybullet", "kinematic"))
    ap.add_argument("--max-steps", type=int, default=400)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--size", default="480x360", help="video frame size WxH")
    ap.add_argument("--out", default="outputs")
    return ap.parse_args()


def slot_pursuit(env: FormationTrackingEnv, obs: dict) -> dict:
    """Nearest primitive towards each UAV's slot around the estimated target, at the target's speed."""
    lib, bounds = env.library, env.refinement_bounds
    local = lib.local_endpoints()  # (15, 3) endpoints in the heading frame
    local = local / np.linalg.norm(local, axis=1, keepdims=True)
    s = env.world.state
    slots = env.estimator.position + env.schedule.template_at(env.time)
    heading = env._headings(s)
    actions = {}
    for agent in env.agents:
        i = env.agent_index[agent]
        c, sn = np.cos(heading[i]), np.sin(heading[i])
        to_heading = np.array([[c, sn, 0.0], [-sn, c, 0.0], [0.0, 0.0, 1.0]])
        offset = slots[i] - s.pos[i]
        d = to_heading @ (offset + 1.0 * env.estimator.velocity)  # aim where the slot is in 1 s
        k = int(np.argmax(local @ (d / max(np.linalg.norm(d), 1e-9))))
        refine = np.zeros(9, np.float32)
        refine[0] = np.clip((np.linalg.norm(d) - lib.radius) / bounds.delta_d, -1, 1)
        # the mean-speed timing: arriving at the target's velocity flies about the target's speed
        # plus a pull towards the slot
        refine[3:6] = np.clip(to_heading @ (env.estimator.velocity + 0.5 * offset) / bounds.max_speed, -1, 1)
        actions[agent] = {"primitive": k, "refine": refine}
    return actions


def main(args: argparse.Namespace) -> dict:
    w, h = (int(v) for v in args.size.split("x"))
    env = FormationTrackingEnv(args.scenario, num_uavs=args.num_uavs, dynamics=args.dynamics, max_steps=args.max_steps,
                               render_mode="rgb_array", render_size=(w, h))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    metrics = run_episode(env, slot_pursuit, seed=args.seed, video=[out / "episode.mp4", out / "episode.gif"],
                          plot=out / "episode_topdown.png")
    env.close()
    keys = ("tracking_error_m", "collision_rate_pct", "formation_error_pct", "min_obstacle_distance_m", "min_uav_distance_m", "path_length_m")
    print(" | ".join(f"{k} {metrics[k]:.3g}" for k in keys) + f" | wrote {out}/episode.mp4, .gif, _topdown.png")
    return metrics


if __name__ == "__main__":
    main(parse())
