import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_fly_world_example_tracks():
    res = subprocess.run([sys.executable, str(ROOT / "examples" / "fly_world.py"), "--seconds", "4", "--num-uavs", "2"],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    rms_cm = float(res.stdout.split("tracking RMS")[1].split("cm")[0])
    assert rms_cm < 5.0


def test_training_scripts_parse_boolean_flags(monkeypatch):
    """--collision-terminates / --student-shield are real booleans (argparse type=bool would read 'False' as True)."""
    import pytest

    pytest.importorskip("stable_baselines3")
    train, pretrain = _load_example(monkeypatch, "train_mappo"), _load_example(monkeypatch, "pretrain_imitation")
    monkeypatch.setattr(sys, "argv", ["train_mappo.py"])
    assert train.parse().collision_terminates is False
    monkeypatch.setattr(sys, "argv", ["train_mappo.py", "--collision-terminates", "--crash-penalty", "20"])
    cfg = train.parse()
    assert cfg.collision_terminates is True and cfg.crash_penalty == 20.0
    env = train.make_env(train.Config(**{**cfg.__dict__, "n_envs": 1, "dynamics": "kinematic"}))
    assert set(env.get_attr("collision_terminates")) == {True} and set(env.get_attr("crash_penalty")) == {20.0}  # one per slot
    env.close()
    monkeypatch.setattr(sys, "argv", ["pretrain_imitation.py", "--student-shield"])
    assert pretrain.parse().student_shield is True
    monkeypatch.setattr(sys, "argv", ["pretrain_imitation.py", "--no-student-shield"])
    assert pretrain.parse().student_shield is False


def test_training_scripts_pass_the_mask_fallback_tolerance_to_the_env(monkeypatch):
    """--mask-fallback-tolerance reaches the env's MaskConfig (negative: off, None); NaN is refused at parse time."""
    import pytest

    pytest.importorskip("stable_baselines3")
    train, pretrain = _load_example(monkeypatch, "train_mappo"), _load_example(monkeypatch, "pretrain_imitation")
    for script, module in (("train_mappo.py", train), ("pretrain_imitation.py", pretrain)):
        monkeypatch.setattr(sys, "argv", [script])
        assert module.parse().mask_fallback_tolerance < 0
        monkeypatch.setattr(sys, "argv", [script, "--mask-fallback-tolerance", "nan"])
        with pytest.raises(SystemExit):
            module.parse()
    monkeypatch.setattr(sys, "argv", ["pretrain_imitation.py", "--mask-fallback-tolerance", "0.1", "--mask-horizon", "2"])
    config = pretrain.env_kwargs(pretrain.parse())["mask_config"]
    assert config.fallback_tolerance == 0.1 and config.horizon == 2.0
    monkeypatch.setattr(sys, "argv", ["pretrain_imitation.py"])
    assert pretrain.env_kwargs(pretrain.parse())["mask_config"].fallback_tolerance is None
    monkeypatch.setattr(sys, "argv", ["train_mappo.py", "--mask-fallback-tolerance", "0.2", "--mask-fallback-brake"])
    cfg = train.parse()
    env = train.make_env(train.Config(**{**cfg.__dict__, "n_envs": 1, "dynamics": "kinematic"}))
    config = env.get_attr("mask_config", [0])[0]
    assert config.fallback_tolerance == 0.2 and config.fallback_brake is True
    monkeypatch.setattr(sys, "argv", ["pretrain_imitation.py"])
    assert pretrain.env_kwargs(pretrain.parse())["mask_config"].fallback_brake is False
    env.close()


def test_training_scripts_pass_the_size_cue_to_their_envs(monkeypatch):
    """--guidance-size-weight/--guidance-size-scale reach the training envs (off by default)."""
    import pytest

    pytest.importorskip("stable_baselines3")
    train, pretrain = _load_example(monkeypatch, "train_mappo"), _load_example(monkeypatch, "pretrain_imitation")
    cue = ["--guidance-size-weight", "0.5", "--guidance-size-scale", "1.8"]
    monkeypatch.setattr(sys, "argv", ["pretrain_imitation.py", *cue])
    kw = pretrain.env_kwargs(pretrain.parse())
    assert (kw["guidance_size_weight"], kw["guidance_size_scale"]) == (0.5, 1.8)
    monkeypatch.setattr(sys, "argv", ["train_mappo.py", *cue])
    cfg = train.parse()
    env = train.make_env(train.Config(**{**cfg.__dict__, "n_envs": 1, "dynamics": "kinematic"}))
    assert env.get_attr("guidance_size_weight", [0])[0] == 0.5 and env.get_attr("guidance_size_scale", [0])[0] == 1.8
    env.close()
    monkeypatch.setattr(sys, "argv", ["train_mappo.py"])
    env = train.make_env(train.Config(**{**train.parse().__dict__, "n_envs": 1, "dynamics": "kinematic"}))
    assert env.get_attr("guidance_size_weight", [0])[0] == 0.0  # the paper's observation by default
    env.close()


def test_train_mappo_obstacles_override_the_scenario(monkeypatch):
    """--obstacles 130 gives every copy a 130-cylinder field on paper-high; a bad spec stops at parse time."""
    import pytest

    pytest.importorskip("stable_baselines3")
    train = _load_example(monkeypatch, "train_mappo")
    for argv, count in ((["--scenario", "paper-high", "--obstacles", "130"], 130), (["--scenario", "paper-high"], 100),
                        (["--scenario", "paper-high", "--obstacles", "low"], 50)):
        monkeypatch.setattr(sys, "argv", ["train_mappo.py", *argv])
        cfg = train.parse()
        env = train.make_env(train.Config(**{**cfg.__dict__, "n_envs": 1, "dynamics": "kinematic"}))
        env.reset()
        assert len(env.get_attr("world")[0].obstacles) == count
        env.close()
    for bad in ("dense", "-5", "1.5"):
        monkeypatch.setattr(sys, "argv", ["train_mappo.py", "--obstacles", bad])
        with pytest.raises(SystemExit):
            train.parse()


def test_train_mappo_lambda_z_reaches_the_reward_and_is_off_by_default(monkeypatch):
    """--lambda-z sets RewardConfig.lambda_z of every training env (the formation-size term, not in eq. 8)."""
    import pytest

    pytest.importorskip("stable_baselines3")
    train = _load_example(monkeypatch, "train_mappo")
    for argv, weight in (([], 0.0), (["--lambda-z", "0.5"], 0.5)):
        monkeypatch.setattr(sys, "argv", ["train_mappo.py", *argv])
        env = train.make_env(train.Config(**{**train.parse().__dict__, "n_envs": 1, "dynamics": "kinematic"}))
        assert env.get_attr("reward_config")[0].lambda_z == weight
        env.close()


def test_train_mappo_writes_tensorboard_events_and_resumes(monkeypatch, tmp_path):
    """--tensorboard DIR gives event files that TensorBoard's reader parses; --resume auto continues the count."""
    import importlib.util

    import pytest

    pytest.importorskip("tensorboard")
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    monkeypatch.syspath_prepend(str(ROOT / "examples"))  # as `python examples/x.py` has it, for _config
    spec = importlib.util.spec_from_file_location("train_mappo", ROOT / "examples" / "train_mappo.py")
    train = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, "train_mappo", train)
    spec.loader.exec_module(train)
    tb = tmp_path / "tb"
    cfg = train.Config(scenario="paper-low", num_uavs=3, dynamics="kinematic", timesteps=96, n_envs=1, n_steps=16,
                       batch_size=48, n_epochs=1, out=str(tmp_path / "run"), tensorboard=str(tb), checkpoint_every=48,
                       seed=1000)
    train.main(cfg)
    events = list(tb.rglob("events.out.tfevents.*"))
    assert events
    acc = EventAccumulator(str(events[0].parent))
    acc.Reload()
    assert {"train/value_loss", "train/initial_ratio_deviation"} <= set(acc.Tags()["scalars"])
    assert (tmp_path / "run" / "latest.zip").is_file() and (tmp_path / "run" / "training_curve.png").is_file()
    train.main(train.Config(**{**cfg.__dict__, "timesteps": 192, "resume": "auto", "tensorboard": ""}))
    rows = train.progress_rows(tmp_path / "run")
    steps = [int(float(r["time/total_timesteps"])) for r in rows]
    assert steps == sorted(steps) and steps[-1] == 192 and len(list((tmp_path / "run").glob("progress*.csv"))) == 2
    # a resumed model keeps its own logits: the warm-start flags say so instead of being dropped silently
    with pytest.warns(UserWarning, match="init-logit-scale"):
        train.main(train.Config(**{**cfg.__dict__, "timesteps": 192, "resume": "auto", "tensorboard": "",
                                   "init_logit_scale": 3.0}))


def test_training_curves_have_labelled_axes_with_ticks(monkeypatch, tmp_path):
    import importlib.util

    monkeypatch.syspath_prepend(str(ROOT / "examples"))  # as `python examples/x.py` has it, for _config
    spec = importlib.util.spec_from_file_location("_curves", ROOT / "examples" / "_curves.py")
    curves = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(curves)
    fig = curves.line_plot([0, 1, 2, 3], [0.5, 0.7, 0.6, 0.8], "t", tmp_path / "c.png", marks=[2], xlabel="epoch",
                           ylabel="accuracy")
    ax = fig.axes[0]
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("epoch", "accuracy")
    assert len(ax.get_xticks()) >= 3 and len(ax.get_yticks()) >= 3
    assert (tmp_path / "c.png").stat().st_size > 5000
    spec = importlib.util.spec_from_file_location("train_mappo", ROOT / "examples" / "train_mappo.py")
    train = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, "train_mappo", train)
    spec.loader.exec_module(train)
    rows = [{"time/total_timesteps": str(s), "rollout/ep_rew_mean": str(-s / 10), "rollout/collision_rate_pct": "0.1",
             "rollout/tracking_error_m": "1.0", "rollout/alive_pct": "90"} for s in (100, 200, 300)]
    fig = train.plot_curve(rows, tmp_path / "fig5.png")
    labels = [(a.get_xlabel(), a.get_ylabel()) for a in fig.axes[:3]]
    assert labels == [("agent-steps", "mean episode return per agent"), ("agent-steps", "collision rate (%)"),
                      ("agent-steps", "tracking error (m)")]
    fig = train.plot_curve(rows, tmp_path / "stages.png", marks=[(150, "stage b"), (250, "stage c")])
    for ax in fig.axes[:3]:  # one dotted line and one label per stage, on every panel
        assert sorted(line.get_xdata()[0] for line in ax.get_lines() if line.get_linestyle() == ":") == [150, 250]
        assert [t.get_text().strip() for t in ax.texts] == ["stage b", "stage c"]


def test_pretrain_imitation_mixes_scenarios_saves_its_samples_and_refits_them(monkeypatch, tmp_path):
    """A DAgger round over two scenarios writes dataset.npz; --rounds 0 --data refits those samples only."""
    import json

    import pytest

    pytest.importorskip("stable_baselines3")
    pretrain = _load_example(monkeypatch, "pretrain_imitation")
    base = ["pretrain_imitation.py", "--num-uavs", "3", "--max-steps", "5", "--epochs", "1", "--torch-threads", "1"]
    monkeypatch.setattr(sys, "argv", base + ["--scenario", "paper-low,paper-high", "--expert", "sensor-planner",
                                             "--episodes", "2", "--rounds", "1", "--out", str(tmp_path / "a")])
    pretrain.main(pretrain.parse())
    log = json.loads((tmp_path / "a" / "bc_log.json").read_text())
    assert log[0]["samples"] == 2 * 3 * 5  # one episode per scenario, 3 UAVs, 5 decisions
    monkeypatch.setattr(sys, "argv", base + ["--rounds", "0", "--data", str(tmp_path / "a" / "dataset.npz"),
                                             "--bc-loss", "ce-mse", "--out", str(tmp_path / "b")])
    pretrain.main(pretrain.parse())
    refit = json.loads((tmp_path / "b" / "bc_log.json").read_text())
    assert refit[0]["samples"] == 30 and "refine_mse" in refit[0]["epochs"][0]
    assert (tmp_path / "b" / "final.zip").is_file() and not (tmp_path / "b" / "dataset.npz").exists()
    for bad in (["--rounds", "0"], ["--scenario", "paper-low,nowhere"], ["--bc-loss", "l1"],
                ["--expert", "vrb", "--expert-repulsion", "0"], ["--expert", "iapf", "--expert-scale-gain", "0.5"],
                ["--expert", "local-planner", "--expert-scale-gain", "-1"], ["--student-refine-noise", "-0.1"],
                ["--student-refine-noise", "nan"], ["--expert", "iapf", "--expert-centre-candidates"],
                ["--expert", "local-planner", "--expert-velocity-scales", "1,x"],
                ["--expert", "local-planner", "--expert-velocity-scales", ""]):
        monkeypatch.setattr(sys, "argv", ["pretrain_imitation.py", *bad])
        with pytest.raises(SystemExit):
            pretrain.parse()
    monkeypatch.setattr(sys, "argv", ["pretrain_imitation.py", "--expert", "local-planner", "--expert-velocity-scales",
                                      "1,0.5,0", "--expert-centre-candidates"])
    cfg = pretrain.parse()
    assert pretrain.velocity_scales(cfg) == (1.0, 0.5, 0.0) and cfg.expert_centre_candidates


def _load_example(monkeypatch, name: str):
    """An example script as a module, with examples/ on sys.path as `python examples/x.py` has it."""
    import importlib.util

    monkeypatch.syspath_prepend(str(ROOT / "examples"))  # as `python examples/x.py` has it, for _config
    spec = importlib.util.spec_from_file_location(name, ROOT / "examples" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, name, mod)  # dataclasses look their module up there
    spec.loader.exec_module(mod)
    return mod


def test_reward_terms_example_prints_every_env_term(monkeypatch, capsys):
    """The reward-scale check reads the env's own term list, the size term included (0 unless --lambda-z)."""
    from gym_uav_formation.rewards import TERMS

    script = _load_example(monkeypatch, "reward_terms")
    off = script.main(script.Config(controller="fly-at-target", seeds="100"))
    on = script.main(script.Config(controller="fly-at-target", seeds="100", lambda_z=1.0))
    assert tuple(off) == TERMS and "r_z" in TERMS
    assert off["r_z"]["mean"] == 0.0 and on["r_z"]["mean"] < 0.0
    assert on["r_f"]["mean"] == off["r_f"]["mean"]  # the other terms do not depend on the size weight
    assert "| r_z |" in capsys.readouterr().out
