"""Command-line flags from a script's config dataclass, shared by the training scripts.

The scripts run as ``python examples/<name>.py`` (their folder is on ``sys.path``), so they import
this as ``_config``. Every field becomes ``--field-name``; booleans get ``--x / --no-x``
(``type=bool`` would read ``--x False`` as true).
"""

from __future__ import annotations

import argparse
from dataclasses import asdict
from typing import TypeVar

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
