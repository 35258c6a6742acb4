"""Fly a swarm along a circle in the physics world and print how well it tracks.

    python examples/fly_world.py --num-uavs 4 --seconds 20 --dynamics pybullet
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass

import numpy as np

from gym_uav_formation.sim import World


@dataclass
class Config:
    num_uavs: int = 4
    seconds: float = 20.0
    radius: float = 2.0  # m, circle the whole swarm flies
    speed: float = 1.0  # m/s along the circle
    dynamics: str = "pybullet"
    obstacles: str = "none"
    seed: int = 0


def parse() -> Config:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    for name, value in vars(Config()).items():
        ap.add_argument("--" + name.replace("_", "-"), type=type(value), default=value)
    return Config(**vars(ap.parse_args()))


def circle(t: float, cfg: Config, n: int):
    """Position, velocity and acceleration of a point on the circle, for every UAV."""
    w = cfg.speed / cfg.radius
    pos = cfg.radius * np.array([np.cos(w * t), np.sin(w * t), 0.0])
    vel = cfg.speed * np.array([-np.sin(w * t), np.cos(w * t), 0.0])
    acc = -cfg.speed * w * np.array([np.cos(w * t), np.sin(w * t), 0.0])
    return (np.tile(v, (n, 1)) for v in (pos, vel, acc))


def main(cfg: Config) -> None:
    world = World(cfg.num_uavs, obstacles=cfg.obstacles, dynamics=cfg.dynamics, seed=cfg.seed)
    start = world.reset(seed=cfg.seed).pos
    offsets = start - start.mean(axis=0)  # keep the start grid as the formation
    centre = start.mean(axis=0) - [cfg.radius, 0.0, 0.0]  # the circle passes through the start
    errors = []
    for k in range(1, int(cfg.seconds * world.ctrl_hz) + 1):
        pos, vel, acc = circle(k * world.ctrl_dt, cfg, cfg.num_uavs)
        ref = centre + offsets + pos
        state = world.step(ref, vel, acc)
        errors.append(np.linalg.norm(state.pos - ref, axis=1))
        if world.contacts:
            print(f"t={world.time:.2f}s contacts: {world.contacts}")
    errors = np.array(errors)[world.ctrl_hz:]  # skip the first second (starting from rest)
    print(f"{cfg.num_uavs} UAVs, {cfg.dynamics}: tracking RMS {np.sqrt(np.mean(errors ** 2)) * 100:.1f} cm, "
          f"max {errors.max() * 100:.1f} cm over {world.time:.1f} s")
    world.close()


if __name__ == "__main__":
    main(parse())
