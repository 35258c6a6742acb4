"""The controller registry: names, module:attr, entry points, the action check and the SB3 adapter."""

import textwrap
import uuid

import numpy as np
import pytest

from gym_uav_formation.baselines.reference import FlyAtTargetController, RandomController
from gym_uav_formation.controllers import (BUILTIN, ENTRY_POINT_GROUP, Controller, available_controllers, checked_act, controller_name,
                                           make_controller)
from gym_uav_formation.envs import FormationTrackingEnv
from gym_uav_formation.harness import EvalConfig, evaluate

TINY = dict(scenario="paper-low", num_uavs=2, obstacles="none", dynamics="kinematic", sensing=None, max_steps=4)


@pytest.fixture
def module(tmp_path, monkeypatch):
    """Write a throwaway importable module; returns its name."""
    def write(source: str) -> str:
        name = f"ctrl_mod_{uuid.uuid4().hex[:8]}"
        (tmp_path / f"{name}.py").write_text(textwrap.dedent(source))
        monkeypatch.syspath_prepend(str(tmp_path))
        return name
    return write


def test_builtin_names_build_protocol_objects():
    assert {"random", "fly-at-target", "iapf", "vrb", "leader", "mappo"} <= set(available_controllers())
    r = make_controller("random", seed=3)
    assert isinstance(r, RandomController) and r.seed == 3 and isinstance(r, Controller)
    assert isinstance(make_controller("fly-at-target"), FlyAtTargetController)
    assert all(":" in v for v in BUILTIN.values())


def test_policies_reexports_the_numpy_references():
    pytest.importorskip("torch")
    import policies.controllers as pc

    assert pc.RandomController is RandomController and pc.FlyAtTargetController is FlyAtTargetController


def test_unknown_specs_raise_value_error_listing_names():
    with pytest.raises(ValueError, match="unknown controller 'nope'.*random.*fly-at-target"):
        make_controller("nope")
    with pytest.raises(ValueError, match="has no attribute 'missing'"):
        make_controller("gym_uav_formation.baselines.reference:missing")
    with pytest.raises(ValueError, match="cannot import 'no_such_module_xyz'"):
        make_controller("no_such_module_xyz:Ctrl")
    with pytest.raises(ValueError, match="does not exist"):
        make_controller("no/such/checkpoint.zip")
    with pytest.raises(TypeError, match="'os:getcwd'"):
        make_controller("os:getcwd")  # a factory that returns no controller


def test_module_attr_class_factory_and_instance(module):
    name = module("""
        from gym_uav_formation.baselines.reference import RandomController
        class Ctrl(RandomController):
            pass
        def factory(seed=0):
            return RandomController(seed=seed + 10)
        INSTANCE = RandomController(seed=7)
    """)
    assert make_controller(f"{name}:Ctrl", seed=2).seed == 2
    assert make_controller(f"{name}:factory", seed=1).seed == 11
    assert make_controller(f"{name}:INSTANCE").seed == 7
    with pytest.raises(TypeError, match="instance"):
        make_controller(f"{name}:INSTANCE", seed=1)


class _Bad:
    name = "bad"

    def __init__(self, mutate):
        self.mutate = mutate

    def reset(self, env_info):
        pass

    def act(self, observations):
        acts = {a: {"primitive": 7, "refine": np.zeros(9, np.float32)} for a in observations}
        return self.mutate(acts)


def _set(agent, key, value):
    def f(acts):
        acts[agent][key] = value
        return acts
    return f


@pytest.mark.parametrize("mutate, message", [
    (_set("uav_0", "refine", np.zeros(3)), r"controller 'bad' returned refine of shape \(3,\) for uav_0, expected \(9,\)"),
    (_set("uav_1", "refine", np.full(9, np.nan)), "controller 'bad' returned refine with NaN or inf for uav_1"),
    (_set("uav_0", "refine", np.full(9, 2.0)), "outside"),
    (_set("uav_0", "primitive", 15), "primitive 15 for uav_0"),
    (_set("uav_0", "primitive", 2.5), "primitive 2.5 for uav_0"),
    (lambda acts: {"uav_0": acts["uav_0"]}, r"no action for live agents \['uav_1'\]"),
    (lambda acts: {**acts, "uav_9": acts["uav_0"]}, "not live"),
    (lambda acts: [1, 2], "returned list"),
    (lambda acts: {a: {"primitive": 1} for a in acts}, "keys 'primitive' and 'refine'"),
])
def test_checked_act_names_controller_agent_and_problem(mutate, message):
    env = FormationTrackingEnv(**TINY)
    obs, _ = env.reset(seed=0)
    with pytest.raises(ValueError, match=message):
        checked_act(_Bad(mutate), obs, env)
    ok = checked_act(_Bad(lambda a: a), obs, env)
    assert set(ok) == set(env.agents) and ok["uav_0"]["refine"].dtype == np.float32
    env.close()


def test_entry_point_of_an_installed_distribution_is_found_and_evaluated(tmp_path, monkeypatch):
    site = tmp_path / "site"
    pkg = site / "mypkg_ep"
    pkg.mkdir(parents=True)
    (pkg / "__init__.py").write_text(textwrap.dedent("""
        from gym_uav_formation.baselines.reference import FlyAtTargetController
        class Ctrl(FlyAtTargetController):
            name = "mine"
            resets = 0
            def reset(self, env_info):
                assert env_info["env"].num_uavs == env_info["num_uavs"] and env_info["seed"] is not None
                type(self).resets += 1
    """))
    info = site / "mypkg_ep-0.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: mypkg-ep\nVersion: 0.0\n")
    (info / "entry_points.txt").write_text(f"[{ENTRY_POINT_GROUP}]\nmine = mypkg_ep:Ctrl\n")
    monkeypatch.syspath_prepend(str(site))
    assert available_controllers()["mine"] == "mypkg_ep:Ctrl"
    assert type(make_controller("mine")).__name__ == "Ctrl"
    cfg = EvalConfig(scenario="paper-low", controller="mine", seeds=[0, 1], num_uavs=2, dynamics="kinematic", max_steps=3,
                     workers=1, env_kwargs={"sensing": None})
    results = evaluate(cfg, progress=False)
    assert [r["seed"] for r in results] == [0, 1] and all(r["steps"] == 3 for r in results)
    import mypkg_ep

    assert mypkg_ep.Ctrl.resets == 2


def test_sb3_controller_flies_a_real_env():
    torch = pytest.importorskip("torch")
    from stable_baselines3 import PPO

    from gym_uav_formation.envs import FlatActionWrapper, FormationTrackingGymEnv
    from policies.controllers import SB3Controller
    from policies.mappo import MAPPO
    from policies.vec_env import make_formation_vec_env

    torch.set_num_threads(1)
    kw = {**TINY, "num_uavs": 3}
    venv = make_formation_vec_env(1, seed=0, **kw)  # per-agent slots, "state" for the critic
    mappo = MAPPO(venv, seed=0, policy_kwargs=dict(features_extractor_kwargs=dict(use_voxels=False)), n_steps=8, batch_size=24)
    venv.close()
    ppo = PPO("MultiInputPolicy", FlatActionWrapper(FormationTrackingGymEnv(**kw)), n_steps=8, batch_size=8, seed=0,
              device="cpu")  # the whole swarm as one agent
    for model in (mappo, ppo):
        ctrl = SB3Controller(model)
        env = FormationTrackingEnv(**kw)
        obs, _ = env.reset(seed=0)
        ctrl.reset({"env": env})
        while env.agents:
            obs, *_ = env.step(checked_act(ctrl, {a: obs[a] for a in env.agents}, env))
        assert env.steps >= 1 and np.isfinite(env.episode_metrics()["tracking_error_m"])
        env.close()


def test_shield_suffix_wraps_any_controller():
    from gym_uav_formation.shield import ShieldedController

    ctrl = make_controller("fly-at-target+shield")
    assert isinstance(ctrl, ShieldedController) and isinstance(ctrl.inner, FlyAtTargetController)
    assert controller_name(ctrl) == "fly-at-target+shield"
    with pytest.raises(ValueError, match="unknown controller"):
        make_controller("nope+shield")
