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

    p_demo = sub.add_parser("demo", help="run the shipped policy for one episode (video, plot, metrics) and fly the "
                                          "foundation formation demo")
    demo.add_arguments(p_demo)
    p_demo.add_argument("--no-policy", action="store_true", help="skip the pretrained-policy episode")
    args = parser.parse_args(argv)
    if args.command == "demo":
        from gym_uav_formation.policy_demo import pretrained_available, run_policy_demo

        if not args.no_policy:
            if pretrained_available():
                run_policy_demo(out=args.out, seed=args.seed)
            else:
                print("no pretrained policy available (install the train extra); skipping the policy episode")
        demo.run_demo(demo.config_from_args(args))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
