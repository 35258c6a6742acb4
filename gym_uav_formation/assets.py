"""Locate packaged data files (URDFs) in a wheel install or a source checkout."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

_SOURCE_URDF_DIR = Path(__file__).resolve().parent.parent / "assets" / "urdf"


def urdf_path(name: str = "cf2x.urdf") -> Path:
    """Return the filesystem path of a URDF shipped with the package.

    Installed wheels carry the top-level ``assets/urdf`` folder as the data package
    ``gym_uav_formation.assets.urdf``; a source checkout that is on ``sys.path`` without
    being installed falls back to ``<repo>/assets/urdf``.
    """
    packaged = resources.files("gym_uav_formation").joinpath("assets", "urdf", name)
    if packaged.is_file():
        # PyBullet needs a real file: wheels installed as directories give one directly
        with resources.as_file(packaged) as path:
            return Path(path)
    candidate = _SOURCE_URDF_DIR / name
    if candidate.is_file():
        return candidate
    raise FileNotFoundError(
        f"URDF {name!r} not found in the installed package data (gym_uav_formation.assets.urdf) "
        f"nor in the source tree ({_SOURCE_URDF_DIR})"
    )
