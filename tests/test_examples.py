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
    import importlib.util

    import pytest

    pytest.importorskip("stable_baselines3")
    monkeypatch.syspath_prepend(str(ROOT / "examples"))  # as `python examples/x.py` has it, for _config

    def load(name):
        spec = importlib.util.spec_from_file_location(name, ROOT / "examples" / f"{name}.py")
        mod = importlib.util.module_from_spec(spec)
        monkeypatch.setitem(sys.modules, name, mod)  # dataclasses look their module up there
        spec.loader.exec_module(mod)
        return mod

    train, pretrain = load("train_mappo"), load("pretrain_imitation")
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
