"""Warm-start the graph MAPPO policy by imitating a classical expert (DAgger + behaviour cloning).

    python examples/pretrain_imitation.py --expert iapf --episodes 12 --rounds 3 --out runs/bc
    python examples/train_mappo.py --resume runs/bc/final.zip ...   # optional PPO fine-tuning

Round 0 flies the expert only (unless ``--init`` gives a student already); each later round flies
the current student (the expert acts with probability ``beta``, halved every round) and labels
every visited state with the expert's action. The student flies with its primitive mask
(``--mask-horizon``, ``--mask-margin``), as it is deployed. ``--init <checkpoint> --dynamics pybullet``
refines a trained policy in full physics (the campaign's DAgger stage,
policies/pretrained/campaign/README.md).
``--scenario a,b,c`` cycles the episodes of a round over several scenarios; ``--expert slot-planner``
(IAPF without its obstacle field), ``--expert sensor-planner`` (the same, avoiding obstacles
from each UAV's own voxel map) and ``--expert local-planner`` (the sensor planner keeping the
formation from observed quantities only) are the campaign's teachers. After each round the policy is
re-fitted on everything collected so far (``--bc-loss nll``, ``ce-mse``, ``soft`` or ``safe-ce-mse``); ``--data`` starts from
an earlier run's samples, and ``--rounds 0 --data`` only refits them. The experts read the env
(IAPF, VRB and the slot planner also its obstacle map); the student only gets its own observation
(voxels, graph, self state).
Writes <out>/final.zip (a MAPPO checkpoint), <out>/dataset.npz (every labelled sample, which
``--data`` of a later run starts from), <out>/bc_log.json, <out>/config.json and the curve of the
behaviour-cloning fits: <out>/bc_progress.csv (one row per epoch) and <out>/training_curve.png;
SB3's logger writes the same per epoch to <out>/progress.csv (and ``--tensorboard DIR``).
"""

from __future__ import annotations

import functools
import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from _config import check_mask_fallback_tolerance, config_parser, mask_config
from _curves import line_plot
from stable_baselines3.common.logger import CSVOutputFormat, Logger, make_output_format
from tqdm.auto import tqdm

from gym_uav_formation.baselines import (IAPFController, LocalPlannerController, SensorPlannerController,
                                         SlotPlannerController, VRBController)
from gym_uav_formation.baselines.common import check_velocity_scales
from gym_uav_formation.rewards import RewardConfig
from policies.controllers import PolicyController, load_policy
from policies.imitation import (LOSSES, LR_SCHEDULES, SOFT_LOSSES, Dataset, Excursions, RefinementNoise, RelabelFar,
                                behaviour_clone, collect)
from policies.mappo import MAPPO
from policies.vec_env import make_formation_vec_env

SENSOR_EXPERTS = ("sensor-planner", "local-planner")
EXPERTS = {"iapf": IAPFController, "vrb": VRBController, "slot-planner": SlotPlannerController,
           "sensor-planner": SensorPlannerController, "local-planner": LocalPlannerController}


@dataclass
class Config:
    scenario: str = "paper-medium"  # or a comma list (e.g. paper-low,paper-medium,paper-high): episode i flies the i-th, cyclically
    num_uavs: int = 6
    dynamics: str = "kinematic"
    max_steps: int = 400  # decisions per episode at most (the env's default; the course usually ends first)
    expert: str = "iapf"
    expert_obstacle_margin: float = 0.4  # clearances [m] the expert's primitive choice keeps (larger = more cautious)
    expert_neighbour_margin: float = 0.5
    expert_repulsion: float = 1.5  # IAPF's obstacle repulsion gain [m^3/s] (IAPFController.repulsion; the baseline's default 1.5)
    expert_scale_gain: float = 0.0  # local-planner's size term [1/s] (LocalPlannerController.scale_gain; 0: the size is free)
    expert_tether_gain: float = 0.0  # local-planner's pull toward the target beyond its tether radius [1/s] (LocalPlannerController.tether_gain; 0: none)
    expert_tether_margin: float = 2.0  # local-planner's tether slack beyond the template's largest slot radius [m]
    expert_velocity_scales: str = "1.0,0.5"  # sensor- and local-planner: terminal velocities tried, as multiples of the goal's (a 0 adds stops)
    expert_centre_candidates: bool = False  # sensor- and local-planner: also try each primitive along its own direction (PrimitiveMapper)
    episodes: int = 12  # per round
    rounds: int = 3  # round 0 = expert only, then DAgger rounds; 0 with --data: one fit on those samples, no flights
    beta: float = 0.5  # expert probability in round 1, halved every later round
    epochs: int = 4  # behaviour-cloning epochs after each round
    batch_size: int = 256
    learning_rate: float = 3e-4
    lr_schedule: str = "constant"  # or "cosine": each round's fit anneals the learning rate to 0 (policies.imitation.behaviour_clone)
    bc_loss: str = "nll"  # or "ce-mse": the primitive's cross-entropy + refine_weight x the refinement mean's squared error; "masked-ce-mse": the same on the masked distribution; "soft" and "safe-ce-mse" use every primitive's expert cost (policies.imitation.behaviour_clone)
    refine_weight: float = 10.0  # of "ce-mse", "masked-ce-mse", "soft" and "safe-ce-mse" (policies.imitation.behaviour_clone)
    soft_temperature: float = 1e-3  # of "soft": the primitive target is softmax(-(cost - min cost) / T) over the allowed primitives [cost units, m^2]
    unsafe_weight: float = 5.0  # of "safe-ce-mse": weight of the student's probability on the primitives the expert scores unsafe
    unsafe_gap: float = 1.0  # of "safe-ce-mse": unsafe = expert cost more than this above the best allowed primitive's
    seed: int = 1000  # episode seeds start here (evaluation uses 0-9)
    out: str = "runs/bc"
    torch_threads: int = 2
    lambda_s: float = 0.1  # the same reward as examples/train_mappo.py (the paper's weight on the scaled snap), for the value targets
    init: str = ""  # start from this checkpoint instead of a fresh policy
    data: str = ""  # start from the samples of this file (an earlier run's <out>/dataset.npz), or of a comma list of them: DAgger aggregates across runs
    voxel_preset: str = "paper"  # voxel front end of a fresh policy (policies.features.VOXEL_PRESETS), as train_mappo.py
    student_shield: bool = False  # fly the student behind its collision shield (as it is deployed)
    student_excursions: float = 0.0  # probability per UAV per episode that the flown student is sent up and ahead of its slot for a while (policies.imitation.Excursions); 0: never
    relabel_far: float = 0.0  # m; > 0: the expert labels only UAVs farther than this from the estimated target, the --init policy's own decisions the rest (policies.imitation.RelabelFar; needs --init and a hard-label loss)
    student_refine_noise: float = 0.0  # std of Gaussian noise on the flown student's refinements ([-1, 1] units; policies.imitation.RefinementNoise, DART); 0: none
    tensorboard: str = ""  # also log the cloning fits to this TensorBoard directory (SB3's logger)
    progress: bool = False  # a progress bar over the cloning epochs
    # the primitive mask of the env (gym_uav_formation.action_mask.MaskConfig): the student flies with it,
    # and the checkpoint records it (as examples/train_mappo.py --mask-horizon/--mask-margin)
    mask_horizon: float = 1.0  # s
    mask_margin: float = 0.3  # m
    mask_open_far_face: bool = False  # free depth columns do not block beyond range - margin (MaskConfig.open_far_face)
    mask_fallback_brake: bool = False  # where no primitive is clear, the env flies a stop (MaskConfig.fallback_brake)
    mask_fallback_tolerance: float = -1.0  # m; >= 0: where no primitive is clear, all within this of the clearest stay allowed (MaskConfig.fallback_tolerance); < 0: the clearest alone
    # the size cue of the observed formation gradient (the env's guidance_size_weight/scale): the student
    # flies with it and the checkpoint records it (as examples/train_mappo.py); 0 = the paper's observation
    guidance_size_weight: float = 0.0
    guidance_size_scale: float = 1.0


def parse() -> Config:
    ap = config_parser(Config, __doc__.splitlines()[0])
    cfg = Config(**vars(ap.parse_args()))
    if cfg.expert not in EXPERTS:
        ap.error(f"--expert must be one of {sorted(EXPERTS)}")
    if cfg.bc_loss not in LOSSES:
        ap.error(f"--bc-loss must be one of {LOSSES}, got {cfg.bc_loss!r}")
    if cfg.bc_loss in SOFT_LOSSES and not hasattr(EXPERTS[cfg.expert], "primitive_labels"):
        ap.error(f"--bc-loss {cfg.bc_loss} needs an expert with per-primitive labels, which {cfg.expert} has not")
    if cfg.lr_schedule not in LR_SCHEDULES:
        ap.error(f"--lr-schedule must be one of {LR_SCHEDULES}, got {cfg.lr_schedule!r}")
    if cfg.bc_loss == "soft" and not cfg.soft_temperature > 0:
        ap.error("--soft-temperature must be > 0")
    if cfg.bc_loss == "safe-ce-mse" and not (cfg.unsafe_weight >= 0 and cfg.unsafe_gap > 0):
        ap.error("--unsafe-weight must be >= 0 and --unsafe-gap > 0")
    if cfg.rounds < 0 or (cfg.rounds == 0 and not cfg.data):
        ap.error("--rounds must be >= 1, or 0 with --data (a fit on saved samples)")
    if cfg.expert != "iapf" and cfg.expert_repulsion != Config.expert_repulsion:
        ap.error("--expert-repulsion is a gain of the iapf expert")
    if cfg.expert != "local-planner" and cfg.expert_scale_gain != Config.expert_scale_gain:
        ap.error("--expert-scale-gain is a gain of the local-planner expert")
    if not (np.isfinite(cfg.expert_scale_gain) and cfg.expert_scale_gain >= 0):
        ap.error("--expert-scale-gain must be finite and >= 0")
    tether = (cfg.expert_tether_gain, cfg.expert_tether_margin)
    if cfg.expert != "local-planner" and tether != (Config.expert_tether_gain, Config.expert_tether_margin):
        ap.error("--expert-tether-gain and --expert-tether-margin are options of the local-planner expert")
    if not all(np.isfinite(v) and v >= 0 for v in tether):
        ap.error("--expert-tether-gain and --expert-tether-margin must be finite and >= 0")
    if not (0.0 <= cfg.student_excursions <= 1.0):
        ap.error("--student-excursions is a probability in [0, 1]")
    if not (np.isfinite(cfg.relabel_far) and cfg.relabel_far >= 0):
        ap.error("--relabel-far must be finite and >= 0 m")
    if cfg.relabel_far > 0 and not cfg.init:
        ap.error("--relabel-far labels the near UAVs with the --init policy's decisions: give --init")
    if cfg.relabel_far > 0 and cfg.bc_loss in SOFT_LOSSES:
        ap.error(f"--relabel-far makes hard labels: use --bc-loss nll, ce-mse or masked-ce-mse, not {cfg.bc_loss}")
    search = (cfg.expert_velocity_scales, cfg.expert_centre_candidates)
    if cfg.expert not in SENSOR_EXPERTS and search != (Config.expert_velocity_scales, Config.expert_centre_candidates):
        ap.error(f"--expert-velocity-scales and --expert-centre-candidates are options of {' and '.join(SENSOR_EXPERTS)}")
    try:
        check_velocity_scales(velocity_scales(cfg))
    except ValueError as err:
        ap.error(f"--expert-velocity-scales {cfg.expert_velocity_scales!r}: {err}")
    check_mask_fallback_tolerance(ap, cfg)
    if not (np.isfinite(cfg.student_refine_noise) and cfg.student_refine_noise >= 0):
        ap.error("--student-refine-noise must be finite and >= 0")
    from gym_uav_formation.envs import SCENARIOS

    unknown = [s for s in scenarios(cfg) if s not in SCENARIOS]
    if unknown or not scenarios(cfg):
        ap.error(f"--scenario: unknown {unknown or cfg.scenario!r}; choose from {sorted(SCENARIOS)}")
    return cfg


def velocity_scales(cfg: Config) -> tuple[float, ...]:
    """``--expert-velocity-scales`` as numbers (``ValueError`` for a non-number)."""
    try:
        return tuple(float(v) for v in cfg.expert_velocity_scales.split(",") if v.strip())
    except ValueError:
        raise ValueError("give a comma list of numbers") from None


def scenarios(cfg: Config) -> list[str]:
    return [s.strip() for s in cfg.scenario.split(",") if s.strip()]


def env_kwargs(cfg: Config, scenario: str = "") -> dict:
    return dict(scenario=scenario or scenarios(cfg)[0], num_uavs=cfg.num_uavs, max_steps=cfg.max_steps, dynamics=cfg.dynamics, reward=RewardConfig(lambda_s=cfg.lambda_s),
                mask_config=mask_config(cfg), guidance_size_weight=cfg.guidance_size_weight,
                guidance_size_scale=cfg.guidance_size_scale)


def main(cfg: Config) -> Path:
    torch.set_num_threads(cfg.torch_threads)
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.json").write_text(json.dumps(asdict(cfg), indent=1))
    venv = make_formation_vec_env(1, seed=cfg.seed, **env_kwargs(cfg))  # gives the model its spaces
    policy_kwargs = dict(features_extractor_kwargs=dict(voxel_preset=cfg.voxel_preset))
    # from_weights: a checkpoint from before the env's primitive_mask entry loads too; keep_progress:
    # the result resumes the PPO run of --init (its step count and optimizer groups)
    model = (MAPPO.from_weights(cfg.init, venv, seed=cfg.seed, keep_progress=True) if cfg.init
             else MAPPO(venv, seed=cfg.seed, device="cpu", policy_kwargs=policy_kwargs))
    formats = [make_output_format("stdout", str(out)), CSVOutputFormat(str(out / "progress.csv"))]
    if cfg.tensorboard:
        formats.append(make_output_format("tensorboard", cfg.tensorboard))
    logger = Logger(str(out), formats)
    bar = tqdm(total=max(cfg.rounds, 1) * cfg.epochs, unit="epoch", disable=not cfg.progress)
    data, log = Dataset(), []
    for path in filter(None, (p.strip() for p in cfg.data.split(","))):
        data.merge(Dataset.load(path))
    if cfg.data:
        print(f"{len(data)} samples from {cfg.data}", flush=True)
        if cfg.bc_loss in SOFT_LOSSES and not data.has_soft_labels:
            raise SystemExit(f"--bc-loss {cfg.bc_loss}: {cfg.data} has no soft labels (it was collected with another loss)")
    t0 = time.time()
    first_student_round = 0 if cfg.init else 1
    gains = {"iapf": dict(repulsion=cfg.expert_repulsion),
             "local-planner": dict(scale_gain=cfg.expert_scale_gain, tether_gain=cfg.expert_tether_gain,
                                   tether_margin=cfg.expert_tether_margin)}.get(cfg.expert, {})
    if cfg.expert in SENSOR_EXPERTS:
        gains.update(velocity_scales=velocity_scales(cfg), centre_candidates=cfg.expert_centre_candidates)
    expert = functools.partial(EXPERTS[cfg.expert], obstacle_margin=cfg.expert_obstacle_margin,
                               neighbour_margin=cfg.expert_neighbour_margin, **gains)
    if cfg.relabel_far > 0:  # the near UAVs keep the --init policy's decisions, whatever the fits do
        teacher = expert
        expert = lambda: RelabelFar(teacher(), load_policy(cfg.init), cfg.relabel_far)  # noqa: E731
    names = scenarios(cfg)
    for rnd in range(cfg.rounds):
        seeds = range(cfg.seed + rnd * cfg.episodes, cfg.seed + (rnd + 1) * cfg.episodes)
        beta = 1.0 if rnd < first_student_round else cfg.beta / 2 ** (rnd - first_student_round)
        student = None if rnd < first_student_round else PolicyController(model.policy, shield=cfg.student_shield)
        if student is not None and cfg.student_refine_noise > 0:
            student = RefinementNoise(student, cfg.student_refine_noise, seed=cfg.seed + rnd)
        if student is not None and cfg.student_excursions > 0:
            student = Excursions(student, cfg.student_excursions, seed=cfg.seed + rnd)

        def progress(seed: int, metrics: dict) -> None:
            keys = ("tracking_error_m", "collision_rate_pct", "formation_error_pct")
            print(f"round {rnd} seed {seed}: " + ", ".join(f"{k} {metrics.get(k, float('nan')):.3g}" for k in keys), flush=True)

        for j, name in enumerate(names):  # episode i of the round flies scenario i mod len(names)
            collect(env_kwargs(cfg, name), expert, list(seeds)[j::len(names)], student=student, beta=beta,
                    rng_seed=cfg.seed + rnd + 1000 * j, dataset=data, progress=progress,
                    soft_labels=cfg.bc_loss in SOFT_LOSSES)
        print(f"round {rnd}: {len(data)} samples after {time.time() - t0:.0f} s; fitting", flush=True)
        hist = fit(model, data, cfg, rnd, epoch_logger(logger, bar, rnd, cfg.epochs, len(data)))
        log.append({"round": rnd, "beta": beta, "samples": len(data), "epochs": hist, "elapsed_s": time.time() - t0})
        model.save(out / f"round{rnd}.zip")
        data.save(out / "dataset.npz")  # every sample so far, for --data of the next run
        (out / "bc_log.json").write_text(json.dumps(log, indent=1))
    if cfg.rounds == 0:  # a refit of saved samples
        hist = fit(model, data, cfg, 0, epoch_logger(logger, bar, 0, cfg.epochs, len(data)))
        log.append({"round": 0, "beta": float("nan"), "samples": len(data), "epochs": hist, "elapsed_s": time.time() - t0})
        (out / "bc_log.json").write_text(json.dumps(log, indent=1))
    bar.close()
    logger.close()
    model.save(out / "final.zip")
    venv.close()
    write_curve(log, out)
    print(f"wrote {out}/final.zip after {time.time() - t0:.0f} s")
    return out / "final.zip"


def epoch_logger(logger: Logger, bar, rnd: int, epochs: int, samples: int):
    """The per-epoch callback of a fit: SB3's logger (stdout, CSV, TensorBoard) and the progress bar."""
    def log_epoch(epoch: int, row: dict) -> None:
        for k, v in row.items():
            logger.record(f"bc/{k}", v)
        logger.record("bc/round", rnd)
        logger.record("bc/samples", samples)
        logger.dump(step=rnd * epochs + epoch)
        bar.update(1)
    return log_epoch


def fit(model: MAPPO, data: Dataset, cfg: Config, rnd: int, log_epoch) -> list[dict]:
    """Behaviour cloning of ``model``'s policy on every sample so far (the config's loss and schedule)."""
    return behaviour_clone(model.policy, data, epochs=cfg.epochs, batch_size=cfg.batch_size,
                           learning_rate=cfg.learning_rate, seed=cfg.seed + rnd, loss=cfg.bc_loss,
                           refine_weight=cfg.refine_weight, soft_temperature=cfg.soft_temperature,
                           unsafe_weight=cfg.unsafe_weight, unsafe_gap=cfg.unsafe_gap, lr_schedule=cfg.lr_schedule,
                           mask_kwargs=mask_kwargs(cfg) if cfg.bc_loss == "masked-ce-mse" else None, log=log_epoch)


def mask_kwargs(cfg: Config) -> dict:
    """The env's :attr:`~FormationTrackingEnv.mask_kwargs` (``--bc-loss masked-ce-mse`` recomputes the samples' masks with them)."""
    from gym_uav_formation.envs import FormationTrackingEnv

    env = FormationTrackingEnv(**env_kwargs(cfg))
    try:
        return env.mask_kwargs
    finally:
        env.close()


def write_curve(log: list[dict], out: Path) -> None:
    """bc_progress.csv (round, epoch, samples and the fit's losses per epoch) and its primitive-accuracy curve."""
    rows = [{"round": r["round"], "epoch": e, "samples": r["samples"], **row}
            for r in log for e, row in enumerate(r["epochs"])]
    if not rows:
        return
    keys = list(rows[0])
    with (out / "bc_progress.csv").open("w") as f:
        f.write(",".join(keys) + "\n" + "".join(",".join(str(row[k]) for k in keys) + "\n" for row in rows))
    plot_curve(out / "bc_progress.csv", out / "training_curve.png")


def plot_curve(progress_csv: Path, out_png: Path) -> None:
    """The primitive accuracy of every cloning epoch, from bc_progress.csv (grey lines: DAgger rounds).

    ``python -c "import sys; sys.path.insert(0, 'examples'); import pretrain_imitation as p;
    p.plot_curve(p.Path('policies/pretrained/light_bc_progress.csv'), p.Path('light.png'))"`` draws the
    light-encoder clone's from its committed data.
    """
    import csv

    rows = list(csv.DictReader(progress_csv.open()))
    acc = [float(r.get("primitive_accuracy") or "nan") for r in rows]
    starts = [i for i, r in enumerate(rows) if int(r["epoch"]) == 0][1:]
    line_plot(range(len(rows)), acc, "behaviour cloning (grey lines: DAgger rounds)", out_png,
              marks=starts, xlabel="epoch (all rounds)", ylabel="primitive accuracy (matches the expert)")


if __name__ == "__main__":
    main(parse())
