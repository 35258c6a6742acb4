"""Learning parity of the new training configuration against the old one (throughput issue).

Trains ``examples/train_mappo.py`` from scratch in kinematic mode for ``--timesteps`` agent-steps
(200k) with seeds 0, 1 and 2 under the old and the new configuration, then evaluates the checkpoint
at every 50k mark on validation seeds (100-104, deterministic actions): the mean episode return per
agent and the tracking error. It writes ``<out>/parity.csv`` and the figure ``docs/parity_train.png``
(mean and one standard deviation across the seeds) and prints the check of the issue: at every mark
the new mean is at least the old mean minus one old standard deviation.

Resumable at the level of a run: a run whose ``final.zip`` exists is not trained again, so the script
can be restarted in a later session and picks up where it stopped. Runs whose folder is gone (a new
machine) keep the evaluations recorded in ``--previous`` (``docs/parity_train.csv``), so a later
session can add seed 2 without training seeds 0 and 1 again:
``python benchmarks/parity_train.py --seeds 2 --train-only`` then ``--seeds 0,1,2 --eval-only``, and
copy ``<out>/parity.csv`` over ``docs/parity_train.csv``.

Usage: python benchmarks/parity_train.py [--timesteps 200000] [--seeds 0,1,2] [--out runs/parity]
                                         [--configs old,new] [--eval-only | --train-only]
"""

from __future__ import annotations

import argparse
import csv
import re
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "examples"))

import train_mappo  # noqa: E402  (the script's Config, env factory and loop, as users run them)

#: the configurations compared: "old" is train_mappo.py's default before the throughput work
#: (batch 256, 10 epochs, the paper voxel front end), "new" the faster candidate. The old runs use 2
#: learner threads and the exact speed-ups (trimmed graph padding, channels-last convolutions, pooled
#: voxels in the rollout buffer) only to fit the session: none of them changes what is computed.
CONFIGS = {
    "old": dict(batch_size=256, n_epochs=10, voxel_preset="paper", learner_threads=2),
    "new": dict(batch_size=256, n_epochs=5, voxel_preset="light", learner_threads=2),
    # a first candidate, dropped: 3x larger minibatches give 6x fewer gradient steps than "old",
    # and it learned about 40k agent-steps later (seed 0)
    "new768": dict(batch_size=768),
}
VALIDATION_SEEDS = (100, 101, 102, 103, 104)


def train(name: str, seed: int, timesteps: int, out: Path) -> Path:
    run = out / f"{name}-s{seed}"
    if (run / "final.zip").exists():
        print(f"{run}: done already", flush=True)
        return run
    cfg = replace(train_mappo.Config(), **CONFIGS[name], seed=seed, timesteps=timesteps, out=str(run),
                  checkpoint_every=50_000)
    t0 = time.time()
    train_mappo.main(cfg)
    (run / "wall_s.txt").write_text(f"{time.time() - t0:.1f}\n")
    return run


def marks(run: Path) -> list[tuple[int, Path]]:
    """(agent-steps, zip) of the 50k checkpoints, the final model standing for the last mark."""
    found = []
    for z in (run / "checkpoints").glob("mappo_*_steps.zip"):
        found.append((int(re.search(r"mappo_(\d+)_steps", z.name).group(1)), z))
    found.sort()
    found = found[:-1] if found and found[-1][0] >= 195_000 else found  # the final model replaces it
    return [(round(s, -4), z) for s, z in found] + [(200_000, run / "final.zip")]


def evaluate(zip_path: Path, cfg: "train_mappo.Config") -> tuple[float, float]:
    """Mean per-agent episode return and tracking error (m) over the validation seeds."""
    from policies.mappo import MAPPO

    returns, tracking = [], []
    venv = train_mappo.make_env(replace(cfg, n_envs=1))
    model = MAPPO.from_weights(str(zip_path), venv)  # runs from before the primitive_mask entry load too
    for seed in VALIDATION_SEEDS:
        venv.seed(seed)
        obs = venv.reset()
        ep_returns: dict[int, float] = {}
        while True:
            action, _ = model.predict(obs, deterministic=True)
            obs, _, dones, infos = venv.step(action)
            for slot, info in enumerate(infos):
                if "episode" in info and slot not in ep_returns:
                    ep_returns[slot] = float(info["episode"]["r"])
            if len(ep_returns) == venv.num_envs:
                tracking.append(float(infos[0]["episode_metrics"]["tracking_error_m"]))
                break
        returns.append(float(np.mean(list(ep_returns.values()))))
    venv.close()
    return float(np.mean(returns)), float(np.mean(tracking))


def plot(rows: list[dict], png: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    for ax, key, label in ((axes[0], "return", "mean episode return per agent"),
                           (axes[1], "tracking_m", "tracking error (m)")):
        for name in sorted({r["config"] for r in rows}):
            steps = sorted({r["steps"] for r in rows if r["config"] == name})
            vals = [[r[key] for r in rows if r["config"] == name and r["steps"] == s] for s in steps]
            mean = np.array([np.mean(v) for v in vals])
            std = np.array([np.std(v) for v in vals])
            ax.plot(steps, mean, marker="o", label=f"{name} ({len(vals[0])} seeds)")
            ax.fill_between(steps, mean - std, mean + std, alpha=0.2)
        ax.set_xlabel("agent-steps")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        ax.legend()
    fig.suptitle("MAPPO from scratch, kinematic paper-medium N=6: validation seeds 100-104, mean +- 1 std over seeds")
    fig.tight_layout()
    fig.savefig(png, dpi=110)
    print(f"wrote {png}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--timesteps", type=int, default=200_000)
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--configs", default="old,new")
    ap.add_argument("--out", default="runs/parity")
    ap.add_argument("--png", default=str(ROOT / "docs" / "parity_train.png"))
    ap.add_argument("--previous", default=str(ROOT / "docs" / "parity_train.csv"),
                    help="earlier results, reused for runs whose folder is gone ('' to ignore)")
    ap.add_argument("--eval-only", action="store_true")
    ap.add_argument("--train-only", action="store_true")
    args = ap.parse_args()
    out = Path(args.out)
    seeds = [int(s) for s in args.seeds.split(",") if s]
    names = [c for c in args.configs.split(",") if c]
    if not args.eval_only:
        for seed in seeds:  # seed-major, so a stopped session leaves old and new pairs, not one config
            for name in names:
                train(name, seed, args.timesteps, out)
    if args.train_only:
        return
    rows = []
    # runs no longer on disk (runs/ is not committed) keep the evaluations recorded in the CSV
    previous = list(csv.DictReader(open(args.previous))) if args.previous and Path(args.previous).exists() else []
    for name in names:
        for seed in seeds:
            run = out / f"{name}-s{seed}"
            if not (run / "final.zip").exists():
                for r in previous:
                    if r["config"] == name and int(r["seed"]) == seed:
                        rows.append(dict(config=name, seed=seed, steps=int(r["steps"]), return_=float(r["return"]),
                                         tracking_m=float(r["tracking_m"])))
                continue
            cfg = replace(train_mappo.Config(), **CONFIGS[name], seed=seed)
            for steps, z in marks(run):
                ret, trk = evaluate(z, cfg)
                rows.append(dict(config=name, seed=seed, steps=steps, return_=ret, tracking_m=trk))
                print(f"{name} seed {seed} {steps:>7d}: return {ret:8.2f}, tracking {trk:.3f} m", flush=True)
    for r in rows:
        r["return"] = r.pop("return_")
    out.mkdir(parents=True, exist_ok=True)
    with (out / "parity.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, ["config", "seed", "steps", "return", "tracking_m"])
        w.writeheader()
        w.writerows(rows)
    if {"old", "new"} <= {r["config"] for r in rows}:
        for key, better in (("return", 1), ("tracking_m", -1)):
            for s in sorted({r["steps"] for r in rows}):
                old = [r[key] for r in rows if r["config"] == "old" and r["steps"] == s]
                new = [r[key] for r in rows if r["config"] == "new" and r["steps"] == s]
                ok = better * np.mean(new) >= better * np.mean(old) - np.std(old)
                print(f"{key:10s} {s:>7d}: old {np.mean(old):8.3f} +- {np.std(old):.3f}, new {np.mean(new):8.3f} "
                      f"+- {np.std(new):.3f}  {'ok' if ok else 'WORSE than old - 1 std'}")
        plot(rows, Path(args.png))


if __name__ == "__main__":
    main()
