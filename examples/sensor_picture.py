"""Save one UAV's 3-channel voxel map next to a top-down view of its scene.

    python examples/sensor_picture.py --obstacles high --seed 0 --out outputs/sensor.png
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np

from gym_uav_formation.plotting import draw_topdown, world_to_pixels
from gym_uav_formation.sensing import SensorConfig, VoxelSensor, heading_axes
from gym_uav_formation.sim import World

CHANNELS = ("depth", "thickness", "known")


def parse() -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--obstacles", default="high")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--altitude", type=float, default=1.5)
    ap.add_argument("--backend", default="analytic", choices=("analytic", "pybullet"))
    ap.add_argument("--out", default="outputs/sensor.png")
    return ap.parse_args()


def busiest_pose(sensor: VoxelSensor, world: World, rng: np.random.Generator, altitude: float, tries: int = 64):
    """Of random poses, the one whose view holds the most obstacle pixels (a telling picture)."""
    pos = np.column_stack([rng.uniform(10, 90, tries), rng.uniform(-12, 12, tries), np.full(tries, altitude)])
    heading = rng.uniform(-np.pi, np.pi, tries)
    img = sensor.scan_at(pos, heading, field=world.obstacles, client=world.client_id)
    score = ((img[:, 0] < 1) & (img[:, 2] > 1 / 50)).mean(axis=(1, 2))
    best = int(np.argmax(score))
    return pos[best], heading[best], img[best]


def channel_panel(img: np.ndarray, scale: int = 3) -> np.ndarray:
    tiles = []
    for name, ch in zip(CHANNELS, img):
        tile = cv2.applyColorMap((ch * 255).astype(np.uint8), cv2.COLORMAP_VIRIDIS)
        tile = cv2.resize(tile, (ch.shape[1] * scale, ch.shape[0] * scale), interpolation=cv2.INTER_NEAREST)
        label = np.full((22, tile.shape[1], 3), 255, np.uint8)
        cv2.putText(label, f"{name} (row 0 = top, column 0 = left)", (4, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
        tiles += [label, tile]
    return np.vstack(tiles)


def main(args: argparse.Namespace) -> Path:
    cfg = SensorConfig(backend=args.backend)
    sensor = VoxelSensor(cfg)
    with World(1, obstacles=args.obstacles, seed=args.seed) as world:
        pos, heading, img = busiest_pose(sensor, world, np.random.default_rng(args.seed), args.altitude)
        area = (pos[0] - 9, pos[1] - 9, pos[0] + 9, pos[1] + 9)
        px = 20.0
        scene = draw_topdown(world.obstacles, np.zeros(1), pos[None, None], area=area, px_per_m=px, time_bar=False,
                             title=f"{args.obstacles} field, seed {args.seed}: UAV at ({pos[0]:.1f}, {pos[1]:.1f}), heading {np.degrees(heading):.0f} deg")
        fwd, left = (a[0, :2] for a in heading_axes(np.array([heading])))
        corners = [pos[:2] + left * cfg.width / 2, pos[:2] + left * cfg.width / 2 + fwd * cfg.depth,
                   pos[:2] - left * cfg.width / 2 + fwd * cfg.depth, pos[:2] - left * cfg.width / 2]
        cv2.polylines(scene, [world_to_pixels(np.array(corners), area, px)], True, (0, 140, 255), 2, cv2.LINE_AA)
        cv2.circle(scene, tuple(int(v) for v in world_to_pixels(pos[:2], area, px)), 6, (0, 0, 220), -1, cv2.LINE_AA)
    panel = channel_panel(img)
    h = max(scene.shape[0], panel.shape[0])
    pad = lambda a: np.vstack([a, np.full((h - a.shape[0], a.shape[1], 3), 255, np.uint8)])  # noqa: E731
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(out), np.hstack([pad(scene), np.full((h, 12, 3), 255, np.uint8), pad(panel)]))
    print(f"wrote {out}")
    return out


if __name__ == "__main__":
    main(parse())
