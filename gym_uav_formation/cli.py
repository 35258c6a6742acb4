"""The ``uav-formation`` command line."""

from __future__ import annotations

import argparse
from typing import Optional, Sequence

from gym_uav_formation import __version__


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(prog="uav-formation", description="gym_uav_formation tools")
    parser.add_argument("--version", action="version", version=f"gym_uav_formation {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    from gym_uav_formation import demo

    p_demo = sub.add_parser("demo", help="fly the built-in demo and write its picture")
    demo.add_arguments(p_demo)
    args = parser.parse_args(argv)
    if args.command == "demo":
        demo.run_demo(demo.config_from_args(args))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
