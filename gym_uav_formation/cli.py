"""The ``uav-formation`` command line: ``demo`` and the evaluation harness (``eval``, ``compare``,
``cross-scale``, ``formation-defs``, ``render``, ``list-controllers``, ``bench``), plus the subcommands
that installed packages add through the :data:`COMMAND_GROUP` entry points (``policy-demo``).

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


COMMAND_GROUP = "gym_uav_formation.commands"
"""Entry-point group of subcommands from other packages: each value is ``add_command(subparsers)``,
which adds its parser and sets ``func(args, parser) -> int`` as its default (``policies`` adds
``policy-demo`` this way)."""


def _plugin_commands(sub) -> dict[str, argparse.ArgumentParser]:
    import importlib.metadata

    out = {}
    for ep in sorted(importlib.metadata.entry_points(group=COMMAND_GROUP), key=lambda e: e.name):
        try:
            add = ep.load()
        except ImportError:  # e.g. the train extra is not installed: the command is simply absent
            continue
        out[ep.name] = add(sub)
    return out


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(prog="uav-formation", description="gym_uav_formation tools")
    parser.add_argument("--version", action="version", version=f"gym_uav_formation {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    from gym_uav_formation import demo
    from gym_uav_formation.harness.commands import add_commands

    p_demo = sub.add_parser("demo", help="run the installed policy demo (the policy-demo subcommand, when a package "
                                          "provides it) and fly the foundation formation demo")
    demo.add_arguments(p_demo)
    p_demo.add_argument("--no-policy", action="store_true", help="skip the policy-demo episode")
    harness = add_commands(sub)
    harness.update(_plugin_commands(sub))
    args = parser.parse_args(argv)
    if args.command == "demo":
        if not args.no_policy:
            if "policy-demo" in harness:
                policy_args = parser.parse_args(["policy-demo", "--out", args.out, "--seed", str(args.seed)])
                policy_args.func(policy_args, harness["policy-demo"])
            else:
                print("no policy-demo command installed (install the train extra); skipping the policy episode")
        demo.run_demo(demo.config_from_args(args))
        return 0
    return int(args.func(args, harness[args.command]))


if __name__ == "__main__":
    raise SystemExit(main())
