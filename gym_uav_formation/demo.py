"""The foundation demo: a 6-UAV circle formation follows a moving target through a
medium-density cylinder field, in full PyBullet physics, headless.

The reference each UAV flies is its formation slot around the target, shaped by a small
reactive guidance (attraction to the slot, repulsion with a tangential part from nearby
cylinders and neighbours). That guidance exists only to make this demo fly cleanly; the
task's real planners (motion primitives, MAPPO, baselines) come with the environments.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gym_uav_formation.plotting import plot_topdown
from gym_uav_formation.sim import World
from gym_uav_formation.sim.obstacles import CylinderField


@dataclass(frozen=True)
class DemoConfig:
    num_uavs: int = 6
    obstacles: str = "medium"
    seed: int = 0
    duration: float = 85.0  # s; the target crosses most of the 100 m field at 1 m/s
    altitude: float = 1.5  # m
    formation_radius: float = 1.5  # m
    target_speed: float = 1.0  # m/s along +x (the paper's)
    sine_amplitude: float = 3.0  # m lateral
    sine_period: float = 25.0  # s
    dynamics: str = "pybullet"
    out: str = "outputs"


def target_state(t: float, cfg: DemoConfig, start: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Target position and velocity: +x at ``target_speed`` with a lateral sinusoid."""
    w = 2 * np.pi / cfg.sine_period
    pos = start + np.array([cfg.target_speed * t, cfg.sine_amplitude * np.sin(w * t), 0.0])
    vel = np.array([cfg.target_speed, cfg.sine_amplitude * w * np.cos(w * t), 0.0])
    return pos, vel


def circle_offsets(n: int, radius: float) -> np.ndarray:
    ang = 2 * np.pi * np.arange(n) / n
    return np.stack([radius * np.cos(ang), radius * np.sin(ang), np.zeros(n)], axis=1)


class ReactiveGuidance:
    """Virtual reference points pulled to their slots and pushed around obstacles (demo only)."""

    def __init__(self, field: CylinderField, start: np.ndarray, dt: float, influence: float = 1.6,
                 k_slot: float = 1.2, k_rep: float = 2.5, max_speed: float = 2.5, uav_spacing: float = 0.8) -> None:
        self.field, self.q, self.dt = field, start.copy(), dt
        self.v = np.zeros_like(start)
        self.influence, self.k_slot, self.k_rep, self.max_speed, self.spacing = influence, k_slot, k_rep, max_speed, uav_spacing

    def update(self, slots: np.ndarray, slot_vel: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        v = slot_vel + self.k_slot * (slots - self.q)
        if len(self.field):
            d_vec = self.q[:, None, :2] - self.field.xy[None]  # (N, K, 2)
            dist = np.linalg.norm(d_vec, axis=-1)
            clear = dist - self.field.radius[None]
            near = clear < self.influence
            n_hat = d_vec / np.maximum(dist, 1e-9)[..., None]
            mag = np.where(near, self.k_rep * (1.0 / np.maximum(clear, 0.05) - 1.0 / self.influence), 0.0)
            # tangential part turns the push around the cylinder, on the side the UAV is heading
            tang = np.stack([-n_hat[..., 1], n_hat[..., 0]], -1)
            side = np.sign(np.sum(tang * v[:, None, :2], axis=-1) + 1e-9)
            push = (mag[..., None] * (n_hat + 0.8 * side[..., None] * tang)).sum(axis=1)
            v[:, :2] += push
        diff = self.q[:, None] - self.q[None]
        dd = np.linalg.norm(diff, axis=-1) + np.eye(len(self.q))
        close = dd < self.spacing
        v += (np.where(close, 1.5 * (self.spacing - dd), 0.0)[..., None] * diff / dd[..., None]).sum(axis=1)
        speed = np.linalg.norm(v, axis=1, keepdims=True)
        v = np.where(speed > self.max_speed, v * self.max_speed / np.maximum(speed, 1e-9), v)
        acc = (v - self.v) / self.dt
        acc = np.clip(acc, -4.0, 4.0)
        v = self.v + acc * self.dt
        self.q = self.q + v * self.dt
        self.v = v
        return self.q.copy(), v.copy(), acc


def run_demo(cfg: DemoConfig = DemoConfig(), verbose: bool = True) -> dict:
    """Fly the demo; write ``<out>/demo_trajectories.png``; return the metrics."""
    world = World(cfg.num_uavs, obstacles=cfg.obstacles, seed=cfg.seed, dynamics=cfg.dynamics)
    try:
        start_target = np.array([*world.field_config.keepout_center, cfg.altitude])
        offsets = circle_offsets(cfg.num_uavs, cfg.formation_radius)
        world.reset(seed=cfg.seed, positions=start_target + offsets)
        guide = ReactiveGuidance(world.obstacles, start_target + offsets, world.ctrl_dt)
        steps = int(round(cfg.duration * world.ctrl_hz))
        times, flown, target, refs = [0.0], [start_target + offsets], [start_target], [start_target + offsets]
        contact_steps = {"obstacle": 0, "uav": 0, "ground": 0}
        wall = time.perf_counter()
        for k in range(1, steps + 1):
            t = k * world.ctrl_dt
            tp, tv = target_state(t, cfg, start_target)
            q, v, a = guide.update(tp + offsets, np.tile(tv, (cfg.num_uavs, 1)))
            state = world.step(q, v, a)
            for kind, hit in world.contact_matrix().items():
                if kind in contact_steps:
                    contact_steps[kind] += int(hit.sum())
            times.append(world.time)
            flown.append(state.pos)
            target.append(tp)
            refs.append(tp + offsets)
        wall = time.perf_counter() - wall
        times, flown, target, refs = map(np.asarray, (times, flown, target, refs))
        pair = np.linalg.norm(flown[:, :, None] - flown[:, None], axis=-1)
        pair[:, np.arange(cfg.num_uavs), np.arange(cfg.num_uavs)] = np.inf
        clearance = world.obstacles.horizontal_clearance(flown.reshape(-1, 3)) - world.params.collision_radius
        metrics = {
            "sim_seconds": float(times[-1]),
            "wall_seconds": wall,
            "real_time_factor": float(times[-1] / wall),
            "slot_error_rms_m": float(np.sqrt(np.mean(np.sum((flown - refs) ** 2, axis=-1)))),
            "centroid_error_rms_m": float(np.sqrt(np.mean(np.sum((flown.mean(1) - target) ** 2, axis=-1)))),
            "min_obstacle_clearance_m": float(clearance.min()),
            "min_uav_distance_m": float(pair.min()),
            "contact_uav_steps": contact_steps,
        }
        out = Path(cfg.out)
        png = plot_topdown(out / "demo_trajectories.png", world.obstacles, times, flown, target,
                           area=world.field_config.area,
                           title=f"{cfg.num_uavs} UAVs, circle formation, {len(world.obstacles)} cylinders ({cfg.obstacles}), seed {cfg.seed}")
        metrics["png"] = str(png)
    finally:
        world.close()
    if verbose:
        print(format_metrics(metrics))
    return metrics


def format_metrics(m: dict) -> str:
    c = m["contact_uav_steps"]
    return (
        f"demo: {m['sim_seconds']:.1f} s simulated in {m['wall_seconds']:.2f} s ({m['real_time_factor']:.0f}x real time) | "
        f"slot RMS {m['slot_error_rms_m']:.2f} m | centroid-target RMS {m['centroid_error_rms_m']:.2f} m | "
        f"min obstacle clearance {m['min_obstacle_clearance_m']:.2f} m | min UAV distance {m['min_uav_distance_m']:.2f} m | "
        f"contact UAV-steps obstacle {c['obstacle']} uav {c['uav']} ground {c['ground']} | wrote {m['png']}"
    )


def add_arguments(parser: argparse.ArgumentParser) -> None:
    d = DemoConfig()
    parser.add_argument("--num-uavs", type=int, default=d.num_uavs)
    parser.add_argument("--obstacles", default=d.obstacles, help="none|low|medium|high or a count")
    parser.add_argument("--seed", type=int, default=d.seed)
    parser.add_argument("--duration", type=float, default=d.duration, help="simulated seconds")
    parser.add_argument("--dynamics", default=d.dynamics, choices=("pybullet", "kinematic"))
    parser.add_argument("--out", default=d.out, help="output folder")


def config_from_args(args: argparse.Namespace) -> DemoConfig:
    obstacles = int(args.obstacles) if str(args.obstacles).isdigit() else args.obstacles
    return DemoConfig(num_uavs=args.num_uavs, obstacles=obstacles, seed=args.seed, duration=args.duration,
                      dynamics=args.dynamics, out=args.out)


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_arguments(ap)
    run_demo(config_from_args(ap.parse_args()))
