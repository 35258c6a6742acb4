"""The harness subcommands of ``uav-formation``: eval, compare, cross-scale, formation-defs, render,
list-controllers and bench.

Each ``add_*`` function fills an ``argparse`` subparser and sets ``func(args, parser) -> int``.
Bad input (unknown controller or scenario, malformed seeds) ends in ``parser.error``: a one-line
message and exit code 2, no traceback. A controller that misbehaves during a run prints an error
and returns 1.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, Callable, Optional

from gym_uav_formation.harness.evaluate import EvalConfig, Job, run_jobs, validate_config
from gym_uav_formation.harness.tables import TABLE_I_COLUMNS, markdown_table, table_rows, write_table

__all__ = ["parse_seeds", "parse_int_list", "add_commands"]


def parse_seeds(text: str) -> list[int]:
    """``"0-9"``, ``"1,3,5"``, ``"7"`` or mixes like ``"0-2,5"`` -> a list of distinct non-negative ints."""
    seeds: list[int] = []
    for part in str(text).split(","):
        part = part.strip()
        try:
            if "-" in part:
                a, b = (int(v) for v in part.split("-"))
                if b < a:
                    raise ValueError
                vals = list(range(a, b + 1))
            else:
                vals = [int(part)]
        except ValueError:
            raise ValueError(f"bad seeds {text!r}: use a range 'a-b' (a <= b), a comma list '1,3,5' or a mix") from None
        seeds += [v for v in vals if v not in seeds]
    if not seeds or min(seeds) < 0:
        raise ValueError(f"bad seeds {text!r}: seeds must be non-negative integers")
    return seeds


def parse_int_list(text: str, what: str) -> list[int]:
    try:
        vals = [int(v) for v in str(text).split(",") if v.strip()]
    except ValueError:
        raise ValueError(f"bad {what} {text!r}: expected comma-separated integers") from None
    if not vals or min(vals) < 1:
        raise ValueError(f"bad {what} {text!r}: expected positive integers")
    return vals


# ---------------------------------------------------------------------- shared options
def _common(p: argparse.ArgumentParser, seeds_default: Optional[str] = None, steps: int = 400) -> None:
    p.add_argument("--seeds", default=seeds_default, help="a range a-b, a comma list or a mix (default 0-4)")
    p.add_argument("--episodes", type=int, default=None, help="number of episodes: the first N seeds (seeds 0..N-1 "
                   "without --seeds)")
    p.add_argument("--num-uavs", type=int, default=None)
    p.add_argument("--dynamics", default="pybullet", choices=("pybullet", "kinematic"))
    p.add_argument("--max-steps", type=int, default=steps)
    p.add_argument("--sensing", default=None, choices=("analytic", "pybullet", "none"),
                   help="voxel sensing backend (default: the env's, analytic); none = zeros, fastest")
    p.add_argument("--num-obstacles", type=int, default=None,
                   help="random cylinders instead of the scenario's density (0 = an empty world)")
    p.add_argument("--target", default=None, choices=("sinusoid", "waypoints", "random"),
                   help="target motion instead of the scenario's")
    p.add_argument("--segment-timing", default=None, choices=("mean-speed", "nominal"),
                   help="the planner's duration rule (default: the env's, mean-speed)")
    p.add_argument("--workers", type=int, default=None, help="parallel processes (default: min(cores, episodes))")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def _seeds(args, parser) -> list[int]:
    try:
        seeds = parse_seeds(args.seeds) if args.seeds is not None else None
    except ValueError as exc:
        parser.error(str(exc))
    if args.episodes is not None:
        if args.episodes < 1:
            parser.error(f"--episodes must be >= 1, got {args.episodes}")
        if seeds is None:
            return list(range(args.episodes))
        if args.episodes > len(seeds):
            parser.error(f"--episodes {args.episodes} needs at least that many seeds, --seeds gives {len(seeds)}")
        return seeds[:args.episodes]
    return seeds if seeds is not None else list(range(5))


def _env_kwargs(args) -> dict:
    out = {} if args.sensing is None else {"sensing": None if args.sensing == "none" else args.sensing}
    for key in ("num_obstacles", "target", "segment_timing"):
        if getattr(args, key, None) is not None:
            out[key] = getattr(args, key)
    return out


def _config(args, parser, scenario: str, controller: str, seeds: list[int], num_uavs: Optional[int] = None,
            label: str = "") -> EvalConfig:
    cfg = EvalConfig(scenario=scenario, controller=controller, seeds=seeds,
                     num_uavs=args.num_uavs if num_uavs is None else num_uavs, dynamics=args.dynamics,
                     max_steps=args.max_steps, workers=args.workers, env_kwargs=_env_kwargs(args), label=label)
    try:
        validate_config(cfg)
    except (ValueError, TypeError) as exc:
        parser.error(str(exc))
    return cfg


def _csv(text: str) -> list[str]:
    return [v.strip() for v in text.split(",") if v.strip()]


def _run(parser, jobs: list[Job], workers: Optional[int], progress: bool, desc: str) -> Optional[list[dict]]:
    n = workers if workers is not None else min(os.cpu_count() or 1, len(jobs))
    try:
        return run_jobs(jobs, max(1, n), progress, desc)
    except (ValueError, TypeError, KeyError) as exc:
        print(f"{parser.prog}: error during the run: {exc}", file=sys.stderr)
        return None


def _episodes_json(path: Path, results: list[dict]) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    keep = [{k: r[k] for k in ("scenario", "controller", "label", "seed", "num_uavs", "steps", "env_kwargs", "metrics")
             if k in r} for r in results]
    path.write_text(json.dumps(keep, indent=1))
    return path


def _report(files: dict) -> None:
    for kind, path in files.items():
        print(f"wrote {kind}: {path}")


# ---------------------------------------------------------------------- eval
def _cmd_eval(args, parser) -> int:
    seeds = _seeds(args, parser)
    cfg = _config(args, parser, args.scenario, args.controller, seeds)
    if args.video and not args.video.endswith((".mp4", ".gif")):
        parser.error(f"--video must end in .mp4 or .gif, got {args.video!r}")
    jobs = [Job(cfg, s, args.video if (args.video and i == 0) else None, args.plot if (args.plot and i == 0) else None)
            for i, s in enumerate(seeds)]
    results = _run(parser, jobs, cfg.workers, not args.no_progress, f"{cfg.label} on {cfg.scenario}")
    if results is None:
        return 1
    rows = table_rows({cfg.label: results})
    print(markdown_table(rows))
    out = Path(args.out)
    files = write_table(out / "eval", {cfg.scenario: rows}, cfg, title=f"{cfg.label} on {cfg.scenario}")
    files["episodes"] = _episodes_json(out / "eval_episodes.json", results)
    _report(files)
    return 0


def add_eval(sub) -> None:
    p = sub.add_parser("eval", help="evaluate one controller on one scenario over seeds; table + provenance")
    p.add_argument("--scenario", default="paper-medium")
    p.add_argument("--controller", default="fly-at-target", help="a name (list-controllers), module:attr or a .zip")
    _common(p)
    p.add_argument("--video", default="", help="record the first episode (.mp4 or .gif)")
    p.add_argument("--plot", default="", help="top-down PNG of the first episode")
    p.add_argument("--out", default="outputs/eval", help="folder for eval.md/.csv/.provenance.json")
    p.set_defaults(func=_cmd_eval)


# ---------------------------------------------------------------------- compare
def _cmd_compare(args, parser) -> int:
    from gym_uav_formation.harness.figures import trajectory_figure

    seeds = _seeds(args, parser)
    scenarios, controllers = _csv(args.scenarios), _csv(args.controllers)
    if not scenarios or not controllers:
        parser.error("--scenarios and --controllers need at least one name each")
    configs = [_config(args, parser, s, c, seeds) for s in scenarios for c in controllers]
    jobs = [Job(cfg, seed) for cfg in configs for seed in seeds]
    results = _run(parser, jobs, args.workers, not args.no_progress, "compare")
    if results is None:
        return 1
    by: dict[tuple[str, str], list[dict]] = {}
    for job, r in zip(jobs, results):
        by.setdefault((job.config.scenario, job.config.label), []).append(r)
    sections = {s: table_rows({c: by[(s, c)] for c in controllers}) for s in scenarios}
    for s, rows in sections.items():
        print(f"## {s}\n{markdown_table(rows)}\n")
    out = Path(args.out)
    files = write_table(out / "table_i", sections, configs, title="Table I: controllers per scenario")
    files["episodes"] = _episodes_json(out / "table_i_episodes.json", results)
    for s in scenarios:
        panels = [(f"{c} (seed {seeds[0]})", by[(s, c)][0]["trajectory"]) for c in controllers]
        files[f"trajectories {s}"] = trajectory_figure(out / f"trajectories_{s}.png", panels)
    _report(files)
    return 0


def add_compare(sub) -> None:
    p = sub.add_parser("compare", help="Table I: several controllers on several scenarios, and trajectory figures")
    p.add_argument("--scenarios", default="paper-low,paper-medium,paper-high")
    p.add_argument("--controllers", default="iapf,vrb,leader,mappo")
    _common(p)
    p.add_argument("--out", default="outputs/compare")
    p.set_defaults(func=_cmd_compare)


# ---------------------------------------------------------------------- cross-scale
def _cmd_cross_scale(args, parser) -> int:
    from gym_uav_formation.harness.figures import bar_chart

    seeds = _seeds(args, parser)
    try:
        test_n = parse_int_list(args.test_n, "--test-n")
    except ValueError as exc:
        parser.error(str(exc))
    sizes = sorted(set(test_n) | {args.train_n})
    configs = [_config(args, parser, args.scenario, args.controller, seeds, num_uavs=n) for n in sizes]
    jobs = [Job(cfg, seed) for cfg in configs for seed in seeds]
    results = _run(parser, jobs, args.workers, not args.no_progress, "cross-scale")
    if results is None:
        return 1
    groups: dict[str, list[dict]] = {}
    for job, r in zip(jobs, results):
        n = job.config.num_uavs
        groups.setdefault(f"{n} (train)" if n == args.train_n else str(n), []).append(r)
    rows = table_rows(groups)
    section = f"{args.controller} trained on N={args.train_n}, tested on {args.scenario}"
    print(f"## {section}\n{markdown_table(rows, label='N')}")
    out = Path(args.out)
    files = write_table(out / "table_iii", {section: rows}, configs, label="N", section_label="setting",
                        title="Table III: cross-scale generalization")
    metrics = {TABLE_I_COLUMNS[k]: ([r[k]["mean"] for r in rows], [r[k]["std"] for r in rows]) for k in TABLE_I_COLUMNS}
    files["figure"] = bar_chart(out / "cross_scale.png", [f"N={r['name']}".replace(" (train)", "*") for r in rows],
                                metrics, title=f"{args.controller} trained on N={args.train_n} (*), {len(seeds)} seeds",
                                xlabel="swarm size")
    files["episodes"] = _episodes_json(out / "table_iii_episodes.json", results)
    _report(files)
    return 0


def add_cross_scale(sub) -> None:
    p = sub.add_parser("cross-scale", help="Table III: one controller at several swarm sizes")
    p.add_argument("--controller", default="mappo")
    p.add_argument("--scenario", default="cross-scale")
    p.add_argument("--train-n", type=int, default=6, help="the N the controller was trained with (also evaluated)")
    p.add_argument("--test-n", default="4,8,12,16")
    _common(p)
    p.add_argument("--out", default="outputs/cross_scale")
    p.set_defaults(func=_cmd_cross_scale)


# ---------------------------------------------------------------------- formation-defs
def _cmd_formation_defs(args, parser) -> int:
    from gym_uav_formation.harness.formation_defs import (FORMATION_DEFS_COLUMNS, formation_defs_configs,
                                                          run_formation_defs)

    seeds = _seeds(args, parser)
    configs = formation_defs_configs(seeds, args.scenario, args.dynamics, args.max_steps, num_uavs=args.num_uavs,
                                     env_kwargs=_env_kwargs(args))
    for cfg in configs:
        try:
            validate_config(cfg)
        except ValueError as exc:
            parser.error(str(exc))
    try:
        out = run_formation_defs(configs, args.out, args.workers, not args.no_progress)
    except (ValueError, TypeError, KeyError) as exc:
        print(f"{parser.prog}: error during the run: {exc}", file=sys.stderr)
        return 1
    print(markdown_table(out["rows"], FORMATION_DEFS_COLUMNS, label="definition"))
    _report(out["files"])
    return 0


def add_formation_defs(sub) -> None:
    p = sub.add_parser("formation-defs", help="Fig. 7: the four formation definitions during a formation switch")
    p.add_argument("--scenario", default="switching")
    _common(p, seeds_default="0-2", steps=120)
    p.add_argument("--out", default="outputs/formation_defs")
    p.set_defaults(func=_cmd_formation_defs)


# ---------------------------------------------------------------------- render
def _cmd_render(args, parser) -> int:
    from gym_uav_formation.harness.evaluate import run_episode_job

    if not args.out.endswith((".mp4", ".gif")):
        parser.error(f"--out must end in .mp4 or .gif, got {args.out!r}")
    try:
        width, height = (int(v) for v in args.size.lower().split("x"))
        if width < 16 or height < 16:
            raise ValueError
    except ValueError:
        parser.error(f"--size must be WIDTHxHEIGHT with both >= 16, got {args.size!r}")
    env_kwargs = {**_env_kwargs(args), "render_size": (width, height)}
    cfg = EvalConfig(scenario=args.scenario, controller=args.controller, seeds=[args.seed], num_uavs=args.num_uavs,
                     dynamics=args.dynamics, max_steps=args.max_steps, workers=1, env_kwargs=env_kwargs)
    try:
        validate_config(cfg)
    except (ValueError, TypeError) as exc:
        parser.error(str(exc))
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    try:
        res = run_episode_job(cfg, args.seed, video=args.out, plot=args.plot or None)
    except (ValueError, TypeError, KeyError) as exc:
        print(f"{parser.prog}: error during the run: {exc}", file=sys.stderr)
        return 1
    m = res["metrics"]
    print(f"{args.controller} on {args.scenario}, seed {args.seed}: {res['steps']} steps, tracking error "
          f"{m['tracking_error_m']:.3f} m, collision rate {m['collision_rate_pct']:.2f} %; wrote {args.out}")
    return 0


def add_render(sub) -> None:
    p = sub.add_parser("render", help="record one episode of a controller to .mp4 or .gif")
    p.add_argument("--controller", default="fly-at-target")
    p.add_argument("--scenario", default="paper-medium")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--num-uavs", type=int, default=None)
    p.add_argument("--dynamics", default="pybullet", choices=("pybullet", "kinematic"))
    p.add_argument("--max-steps", type=int, default=400)
    p.add_argument("--sensing", default=None, choices=("analytic", "pybullet", "none"))
    p.add_argument("--plot", default="", help="also the top-down PNG")
    p.add_argument("--size", default="480x360", help="frame size WIDTHxHEIGHT (default 480x360)")
    p.add_argument("--out", default="outputs/episode.mp4")
    p.set_defaults(func=_cmd_render)


# ---------------------------------------------------------------------- list-controllers
def _cmd_list(args, parser) -> int:
    from gym_uav_formation.controllers import checkpoint_resolvers, controller_sources, resolve_spec

    for name, (origin, target) in controller_sources().items():
        try:
            resolve_spec(name)
            status = "ok"
        except (ValueError, ImportError) as exc:
            status = f"unavailable ({exc})"
        print(f"{name:16s} {origin:34s} {target}  [{status}]")
    for name, (origin, target) in checkpoint_resolvers().items():
        print(f"{name:16s} {origin:34s} {target}  [checkpoint resolver]")
    print("also: any module:attr (class, factory or instance), or a checkpoint that a resolver reads")
    return 0


def add_list(sub) -> None:
    p = sub.add_parser("list-controllers", help="the controller names eval/compare accept")
    p.set_defaults(func=_cmd_list)


# ---------------------------------------------------------------------- bench
BENCHES: dict[str, tuple[str, list[str], list[str]]] = {
    # name: (script, quick args, full args)
    "sim": ("bench_sim.py", ["--repeats", "1", "--seconds", "0.5", "--sizes", "6"], []),
    "sensing": ("bench_sensing.py", ["--repeats", "2", "--pybullet-repeats", "1"], []),
    "env": ("bench_env.py", ["--repeats", "1", "--steps", "5", "--sizes", "6"], []),
    "policy": ("bench_policy.py", ["--repeats", "5", "--train-steps", "1536"], []),
    "planning": ("bench_planning.py", ["--decisions", "10", "--repeats", "2"], []),
    "baselines": ("bench_baselines.py", ["--decisions", "3"], []),
    "shield": ("bench_shield.py", ["--repeats", "3"], []),
    "train": ("bench_train.py", ["--steps", "1536", "--dynamics", "kinematic", "--configs", "default,new"], []),
    "rllib": ("bench_rllib.py", ["--quick"], []),
}


def _benchmarks_dir() -> Optional[Path]:
    root = Path(__file__).resolve().parents[2]
    return root / "benchmarks" if (root / "benchmarks" / "bench_sim.py").is_file() else None


def _cmd_bench(args, parser) -> int:
    folder = _benchmarks_dir()
    if folder is None:
        parser.error("bench runs the scripts in benchmarks/ of a source checkout; none was found next to the package")
    names = _csv(args.only) if args.only else list(BENCHES)
    unknown = [n for n in names if n not in BENCHES]
    if unknown:
        parser.error(f"unknown benchmark(s) {unknown}; choose from {list(BENCHES)}")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(folder.parent), os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep))
    report: dict[str, Any] = {"quick": bool(args.quick), "date": time.strftime("%Y-%m-%d"), "results": {}}
    for name in names:
        script, quick, full = BENCHES[name]
        if name in ("policy", "train") and importlib.util.find_spec("torch") is None:
            report["results"][name] = {"skipped": "needs torch (the train extra)"}
            continue
        if name == "rllib" and importlib.util.find_spec("ray") is None:
            report["results"][name] = {"skipped": "needs ray[rllib] (the rllib extra, in a venv of its own)"}
            continue
        cmd = [sys.executable, str(folder / script), *(quick if args.quick else full)]
        print(f"running {' '.join(cmd[1:])}", file=sys.stderr, flush=True)
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, cwd=folder.parent, env=env, capture_output=True, text=True)
        entry: dict[str, Any] = {"seconds": round(time.perf_counter() - t0, 2), "returncode": proc.returncode}
        lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("{")]
        if proc.returncode == 0 and lines:
            entry["result"] = json.loads(lines[-1])
        else:
            entry["error"] = (proc.stderr or proc.stdout)[-2000:]
        report["results"][name] = entry
    text = json.dumps(report, indent=1)
    print(text)
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(text)
    return 0 if all("error" not in e for e in report["results"].values()) else 1


def add_bench(sub) -> None:
    p = sub.add_parser("bench", help="run the scripts in benchmarks/ and print their results as one JSON")
    p.add_argument("--quick", action="store_true", help="tiny settings (seconds, not minutes)")
    p.add_argument("--only", default="", help=f"comma list of {list(BENCHES)}")
    p.add_argument("--json", default="", help="also write the JSON here")
    p.set_defaults(func=_cmd_bench)


COMMANDS: list[Callable] = [add_eval, add_compare, add_cross_scale, add_formation_defs, add_render, add_list, add_bench]


def add_commands(sub) -> dict[str, argparse.ArgumentParser]:
    """Add every harness subcommand to ``sub`` (from ``add_subparsers``); returns ``{name: parser}``."""
    before = set(sub.choices)
    for add in COMMANDS:
        add(sub)
    return {name: p for name, p in sub.choices.items() if name not in before}
