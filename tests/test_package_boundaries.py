"""The simulator package never imports the learning package, torch or matplotlib: plug-ins come in
through entry points (setup.cfg), and stepping an env draws no figure."""

import json
import subprocess
import sys

CODE = r"""
import json, pkgutil, sys, importlib
import numpy as np
import gym_uav_formation
names = sorted(m.name for m in pkgutil.walk_packages(gym_uav_formation.__path__, "gym_uav_formation."))
for name in names:
    importlib.import_module(name)
after_import = sorted(k for k in ("policies", "torch", "matplotlib") if k in sys.modules)
from gym_uav_formation.envs import FormationTrackingEnv
from gym_uav_formation.controllers import BUILTIN, make_controller
env = FormationTrackingEnv("paper-low", num_uavs=3, dynamics="kinematic", max_steps=3)
obs, _ = env.reset(seed=0)
for name in BUILTIN:
    ctrl = make_controller(name)
    ctrl.reset({"env": env, "num_uavs": 3, "agents": list(env.agents), "seed": 0})
    ctrl.act(obs)
while env.agents:
    obs, *_ = env.step({a: {"primitive": 7, "refine": np.zeros(9)} for a in env.agents})
after_step = sorted(k for k in ("policies", "torch", "matplotlib") if k in sys.modules)
print(json.dumps({"modules": len(names), "after_import": after_import, "after_step": after_step}))
"""


def test_no_module_of_the_simulator_imports_policies_torch_or_matplotlib():
    out = subprocess.run([sys.executable, "-c", CODE], capture_output=True, text=True, check=True).stdout
    got = json.loads(out.strip().splitlines()[-1])
    assert got["modules"] >= 40  # every module was walked
    assert got["after_import"] == []
    assert got["after_step"] == []


def test_the_learning_package_plugs_in_through_entry_points():
    from importlib.metadata import entry_points

    from gym_uav_formation.cli import COMMAND_GROUP
    from gym_uav_formation.controllers import BUILTIN, CHECKPOINT_GROUP, ENTRY_POINT_GROUP

    assert not any(v.startswith("policies") for v in BUILTIN.values())
    controllers = {ep.name: ep.value for ep in entry_points(group=ENTRY_POINT_GROUP)}
    assert controllers["mappo"] == "policies.controllers:load_pretrained"
    assert {ep.value for ep in entry_points(group=CHECKPOINT_GROUP)} >= {"policies.controllers:resolve_checkpoint"}
    assert {ep.name for ep in entry_points(group=COMMAND_GROUP)} >= {"policy-demo"}
