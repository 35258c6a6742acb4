"""Fly the foundation demo for a few seconds and record chase-camera video (MP4 + GIF).

    python examples/record_video.py --seconds 6 --fps 24 --camera chase --out outputs

Writes <out>/demo.mp4 (H.264), <out>/demo.gif (half size by default) and <out>/demo_topdown.png. Needs the video
extra: pip install gym_uav_formation[video]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np

from gym_uav_formation.demo import DemoConfig, ReactiveGuidance, circle_offsets, target_state
from gym_uav_formation.plotting import plot_topdown
from gym_uav_formation.render import CAMERAS, Renderer, VideoRecorder
from gym_uav_formation.sim import World


def parse() -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--num-uavs", type=int, default=6)
    ap.add_argument("--obstacles", default="medium", help="none|low|medium|high or a count")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--seconds", type=float, default=6.0, help="simulated seconds to record")
    ap.add_argument("--fps", type=float, default=24.0, help="video frames per simulated second")
    ap.add_argument("--width", type=int, default=640)
    ap.add_argument("--height", type=int, default=480)
    ap.add_argument("--camera", default="chase", choices=sorted(CAMERAS))
    ap.add_argument("--gif-scale", type=float, default=0.5, help="GIF size relative to the MP4 (GIFs are large)")
    ap.add_argument("--out", default="outputs", help="output folder")
    return ap.parse_args()


def main(args: argparse.Namespace) -> None:
    obstacles = int(args.obstacles) if str(args.obstacles).isdigit() else args.obstacles
    cfg = DemoConfig(num_uavs=args.num_uavs, obstacles=obstacles, seed=args.seed)

    # The world: a circle formation around the target's start, inside the obstacle keep-out zone.
    world = World(cfg.num_uavs, obstacles=cfg.obstacles, seed=cfg.seed)
    start_target = np.array([*world.field_config.keepout_center, cfg.altitude])
    offsets = circle_offsets(cfg.num_uavs, cfg.formation_radius)
    world.reset(seed=cfg.seed, positions=start_target + offsets)
    guide = ReactiveGuidance(world.obstacles, start_target + offsets, world.ctrl_dt)
    renderer = Renderer(world, args.width, args.height, camera=args.camera, trail_length=int(3 * args.fps))

    out = Path(args.out)
    times, flown, target = [], [], []
    n_frames = int(round(args.seconds * args.fps))
    try:
        with VideoRecorder(out / "demo.mp4", fps=args.fps) as mp4, VideoRecorder(out / "demo.gif", fps=args.fps) as gif:
            k = 0
            for i in range(n_frames):
                # advance the physics to the time of frame i + 1
                while world.time < (i + 1) / args.fps - 1e-9:
                    k += 1
                    tp, tv = target_state(k * world.ctrl_dt, cfg, start_target)
                    q, v, a = guide.update(tp + offsets, np.tile(tv, (cfg.num_uavs, 1)))
                    state = world.step(q, v, a)
                    times.append(world.time), flown.append(state.pos), target.append(tp)
                frame = renderer.render(target[-1], slots=target[-1] + offsets)
                mp4.append(frame)
                gif.append(cv2.resize(frame, None, fx=args.gif_scale, fy=args.gif_scale, interpolation=cv2.INTER_AREA))
        png = plot_topdown(out / "demo_topdown.png", world.obstacles, np.array(times), np.array(flown), np.array(target),
                           title=f"{cfg.num_uavs} UAVs, {args.seconds:g} s")
    finally:
        world.close()

    ms = 1000 * np.median(renderer.frame_times)
    print(f"rendered {n_frames} frames at {args.width}x{args.height} ({args.camera}): {ms:.1f} ms a frame (median); "
          f"wrote {out / 'demo.mp4'}, {out / 'demo.gif'}, {png}")


if __name__ == "__main__":
    main(parse())
