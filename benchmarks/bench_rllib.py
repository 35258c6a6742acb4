"""Training throughput on Ray RLlib (1 and 2 env runners) beside SB3 MAPPO, same scenario, same run.

The workload is ``examples/train_rllib.py``'s default configuration from scratch (paper-low,
N = 6, kinematic; 1536 agent-steps per PPO iteration, minibatches of 256, 5 epochs, the paper
encoder). SB3 MAPPO runs the same update budget (2 env subprocesses x 128 steps x 6 slots =
1536 per update, batch 256, 5 epochs, 2 learner threads). Both count every agent slot, the
inactive (crashed) ones included; the SB3 row prints their share.

Per configuration: one warm-up iteration, then ``--iterations`` timed ones; the table gives the
median iteration's agent-steps/s and its split into sampling and learning (RLlib's own
``env_runner_sampling_timer`` and ``learner_update_timer``).

Usage: python benchmarks/bench_rllib.py [--iterations 4] [--configs sb3,rllib-1,rllib-2] [--json out.json]
"""

from __future__ import annotations

import argparse
import statistics
import time

from _common import emit, machine, today

try:
    import ray
    import torch

    from policies.mappo import MAPPO
    from policies.rllib.algorithm import ppo_config
    from policies.vec_env import make_formation_vec_env
except ImportError:  # the rllib extra is not installed
    ray = None

ENV = dict(scenario="paper-low", num_uavs=6, dynamics="kinematic", crash_penalty=50.0)
BATCH, MINIBATCH, EPOCHS, FRAGMENT = 1536, 256, 5, 128


def measure_rllib(runners: int, iterations: int) -> dict:
    algo = ppo_config(ENV, num_env_runners=runners, rollout_fragment_length=FRAGMENT, train_batch_size=BATCH,
                      minibatch_size=MINIBATCH, num_epochs=EPOCHS, seed=0).build_algo()
    algo.train()  # warm-up: actor start, first episodes
    rows = []
    for _ in range(iterations):
        t0 = time.perf_counter()
        r = algo.train()
        wall = time.perf_counter() - t0
        steps = int(sum(r["env_runners"].get("num_agent_steps_sampled", {}).values()))
        rows.append({"wall_s": wall, "agent_steps": steps, "sample_s": float(r["timers"]["env_runner_sampling_timer"]),
                     "learn_s": float(r["timers"]["learner_update_timer"])})
    algo.stop()
    mid = sorted(rows, key=lambda x: x["agent_steps"] / x["wall_s"])[len(rows) // 2]
    return {"config": f"rllib-{runners}", "env_runners": runners, "agent_steps_per_s": mid["agent_steps"] / mid["wall_s"],
            "iteration_s": mid["wall_s"], "sample_s": mid["sample_s"], "learn_s": mid["learn_s"],
            "agent_steps_per_iteration": mid["agent_steps"], "per_iteration": rows}


def measure_sb3(iterations: int) -> dict:
    from bench_train import PhaseClock

    torch.set_num_threads(1)
    venv = make_formation_vec_env(2, subprocess=True, seed=0, **ENV)
    model = MAPPO(venv, n_steps=FRAGMENT, batch_size=MINIBATCH, n_epochs=EPOCHS, learner_threads=2, seed=0)
    model.learn(BATCH)  # warm-up
    rows = []
    for _ in range(iterations):
        clock = PhaseClock()
        t0 = time.perf_counter()
        model.learn(BATCH, callback=clock, reset_num_timesteps=False)
        wall = time.perf_counter() - t0
        rows.append({"wall_s": wall, "agent_steps": clock.slots, "live_share": clock.live / max(clock.slots, 1),
                     "sample_s": clock.rollout_s, "learn_s": wall - clock.rollout_s})
    venv.close()
    mid = sorted(rows, key=lambda x: x["agent_steps"] / x["wall_s"])[len(rows) // 2]
    return {"config": "sb3", "env_runners": "2 subprocesses", "agent_steps_per_s": mid["agent_steps"] / mid["wall_s"],
            "iteration_s": mid["wall_s"], "sample_s": mid["sample_s"], "learn_s": mid["learn_s"],
            "agent_steps_per_iteration": mid["agent_steps"],
            "live_share": statistics.median(r["live_share"] for r in rows), "per_iteration": rows}


def projection(row: dict, nodes: int, runners_per_node: int = 2) -> float:
    """Agent-steps/s on ``nodes`` nodes of ``runners_per_node`` runners each, from one run's split.

    RLlib's PPO is synchronous: an iteration samples (all runners in parallel), then learns (one
    learner). Sampling scales with the runner count, learning not, so
    ``rate(K) = B / (t_sample * r / (K * r_node) + t_learn)``, bounded by ``B / t_learn``.
    """
    r = max(int(row["env_runners"]), 1)
    t_sample = row["sample_s"] * r / (nodes * runners_per_node)
    return row["agent_steps_per_iteration"] / (t_sample + row["learn_s"])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--iterations", type=int, default=4)
    ap.add_argument("--configs", default="sb3,rllib-1,rllib-2")
    ap.add_argument("--quick", action="store_true", help="one timed iteration each")
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    if ray is None:
        print("bench_rllib: skipped, ray[rllib] is not installed (pip install -e '.[train,rllib]' in its own venv)")
        return
    iterations = 1 if args.quick else args.iterations
    rows = []
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, ignore_reinit_error=True)
    for name in [c for c in args.configs.split(",") if c]:
        row = measure_sb3(iterations) if name == "sb3" else measure_rllib(int(name.split("-")[1]), iterations)
        rows.append(row)
        live = f" (live share {100 * row['live_share']:.0f}%)" if "live_share" in row else ""
        print(f"{name:8s} {row['agent_steps_per_s']:7.1f} agent-steps/s{live}; iteration {row['iteration_s']:.1f} s: "
              f"sample {row['sample_s']:.1f} s, learn {row['learn_s']:.1f} s", flush=True)
    ray.shutdown()
    ref = next((r for r in rows if r["config"] == "sb3"), None)
    for row in rows:
        if ref is not None:
            row["ratio_vs_sb3"] = row["agent_steps_per_s"] / ref["agent_steps_per_s"]
        if row["config"].startswith("rllib"):
            row["projection"] = {f"{k}_nodes": projection(row, k) for k in (1, 2, 4, 8, 16)}
            row["learner_bound"] = row["agent_steps_per_iteration"] / row["learn_s"]
    emit({"date": today(), "machine": machine(), "env": ENV, "batch": BATCH, "minibatch": MINIBATCH, "epochs": EPOCHS,
          "rows": rows}, args.json)


if __name__ == "__main__":
    main()
