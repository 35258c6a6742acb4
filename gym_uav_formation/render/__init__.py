"""Headless rendering (PyBullet TinyRenderer plus 2D overlays) and MP4/GIF video.

    from gym_uav_formation.render import Renderer, VideoRecorder

    renderer = Renderer(world, 640, 480, camera="chase")
    with VideoRecorder("outputs/run.mp4", fps=24) as video:
        for ...:
            world.step(...)
            video.append(renderer.render(target_pos))

The video writers import imageio-ffmpeg / Pillow lazily, so rendering works without the
``video`` extra.
"""

from gym_uav_formation.render.camera import (CAMERAS, CameraPose, CameraRig, ChaseCamera, FieldCamera, FixedCamera,
                                             OverviewCamera, Projection, SceneState, make_camera, project_points)
from gym_uav_formation.render.frame import TARGET_RGB, Renderer, uav_colours
from gym_uav_formation.render.video import FORMATS, VideoRecorder, write_video

__all__ = [
    "CAMERAS", "CameraPose", "CameraRig", "ChaseCamera", "FieldCamera", "FixedCamera", "OverviewCamera",
    "Projection", "SceneState", "make_camera", "project_points",
    "TARGET_RGB", "Renderer", "uav_colours",
    "FORMATS", "VideoRecorder", "write_video",
]
