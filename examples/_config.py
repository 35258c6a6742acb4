"""Command-line flags from a script's config dataclass, shared by the training scripts.

The scripts run as ``python examples/<name>.py`` (their folder is on ``sys.path``), so they import
this as ``_config``. Every field becomes ``--field-name``; booleans get ``--x / --no-x``
(``type=bool`` would read ``--x False`` as true).
"""

from __future__ import annotations

import argparse
from dataclasses import asdict
from typing import TypeVar

import numpy as np

from gym_uav_formation.action_mask import MaskConfig

T = TypeVar("T")


def config_parser(config_cls: type, description: str) -> argparse.ArgumentParser:
    """An ``ArgumentParser`` with one flag per field of ``config_cls``, defaulting to its default."""
    ap = argparse.ArgumentParser(description=description)
    for name, value in asdict(config_cls()).items():
        flag = "--" + name.replace("_", "-")
        if isinstance(value, bool):
            ap.add_argument(flag, action=argparse.BooleanOptionalAction, default=value)
        else:
            ap.add_argument(flag, type=type(value), default=value)
    return ap


def mask_config(cfg) -> MaskConfig:
    """The env's primitive mask from a script's ``--mask-*`` flags (a negative ``--mask-fallback-tolerance``: None, off)."""
    t = float(cfg.mask_fallback_tolerance)
    return MaskConfig(horizon=cfg.mask_horizon, margin=cfg.mask_margin, open_far_face=cfg.mask_open_far_face,
                      fallback_tolerance=None if t < 0 else t, fallback_brake=bool(getattr(cfg, "mask_fallback_brake", False)))


def check_mask_fallback_tolerance(ap: argparse.ArgumentParser, cfg) -> None:
    """Refuse a NaN or infinite ``--mask-fallback-tolerance`` at parse time, before any flight."""
    if not np.isfinite(cfg.mask_fallback_tolerance):
        ap.error(f"--mask-fallback-tolerance must be finite (negative: off), got {cfg.mask_fallback_tolerance!r}")
