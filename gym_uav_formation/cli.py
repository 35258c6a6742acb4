"""The ``uav-formation`` command line: ``demo`` and the evaluation harness (``eval``, ``compare``,
``cross-scale``, ``formation-defs``, ``render``, ``list-controllers``, ``bench``).

    uav-formation eval --scenario paper-medium --controller iapf --seeds 0-9 --out outputs/eval
    uav-formation compare --scenarios paper-low,paper-medium,paper-high --controllers iapf,vrb,leader,mappo
    uav-formation cross-scale --controller mappo --train-n 6 --test-n 4,8,12,16
    uav-formation formation-defs --out outputs/formation_defs
    uav-formation render --controller mappo --scenario paper-medium --out episode.mp4
"""

from __future__ import annotations

import argparse
from typing import Optional, Sequence

from gym_uav_formation import __version__


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(prog="uav-formation", description="gym_uav_formation tools")
    parser.add_argument("--version", action="version", version=f"gym_uav_formation {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    from gym_uav_formation import demo
    from gym_uav_formation.harness.commands import add_commands

    p_demo = sub.add_parser("demo", help="run the shipped policy for one episode (video, plot, metrics) and fly the "
                                          "foundation formation demo")
    demo.add_arguments(p_demo)
    p_demo.add_argument("--no-policy", action="store_true", help="skip the pretrained-policy episode")
    harness = add_commands(sub)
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
    return int(args.func(args, harness[args.command]))


if __name__ == "__main__":
    raise SystemExit(main())
