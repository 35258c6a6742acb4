"""The registered environments: standard API checkers, determinism, rewards, episodes and bad input."""

import pickle
import types

import gymnasium
import numpy as np
import pettingzoo
import pytest
from pettingzoo.utils import parallel_to_aec, wrappers
from pettingzoo.test import api_test, max_cycles_test, parallel_api_test, parallel_seed_test, render_test

import gym_uav_formation
from gym_uav_formation import formation_tracking_v0
from gym_uav_formation.envs import FlatActionWrapper, FormationTrackingEnv, FormationTrackingGymEnv
from gym_uav_formation.sim import CylinderField

FAST = dict(dynamics="kinematic", max_steps=12)


CRUISE = np.zeros(9, np.float32)
CRUISE[3] = 0.4  # terminal velocity 3 m/s straight ahead: under the mean-speed timing the segment flies about that


def straight(env, refine=None):
    """Every live agent flies primitive 7 (straight ahead, level) at cruise speed."""
    r = CRUISE if refine is None else refine
    return {a: {"primitive": 7, "refine": r} for a in env.agents}


def random_actions(env, rng):
    return {a: {"primitive": int(rng.integers(15)), "refine": rng.uniform(-1, 1, 9).astype(np.float32)} for a in env.agents}


def test_registration_and_names():
    par = pettingzoo.make("parallel", gym_uav_formation.ENV_ID, num_uavs=4, **FAST)
    assert isinstance(par, FormationTrackingEnv)
    assert par.possible_agents == ["uav_0", "uav_1", "uav_2", "uav_3"]
    gym_env = gymnasium.make(gym_uav_formation.ENV_ID, num_uavs=4, **FAST)
    assert isinstance(gym_env.unwrapped, FormationTrackingGymEnv)
    assert gym_env.observation_space["voxels"].shape == (4, 3, 50, 100)
    assert formation_tracking_v0.parallel_env(**FAST).num_uavs == 6
    aec = formation_tracking_v0.env(**FAST)
    aec.reset(seed=0)
    assert aec.agent_selection == "uav_0"
    for env in (par, gym_env, aec):
        env.close()


class _StraightAhead(gymnasium.spaces.Dict):
    """The env's action space, sampling primitive 7 at its nominal refinement."""

    def sample(self, mask=None, probability=None):
        return {"primitive": 7, "refine": np.zeros(9, np.float32)}


class _Calm(FormationTrackingEnv):
    # max_cycles_test samples unseeded random actions in full physics, and a UAV that crashes within
    # its 4 steps breaks the test's per-agent step count (seen once in a clean CI run)
    def action_space(self, agent):
        return _StraightAhead(super().action_space(agent).spaces)


CALM_MODULE = types.SimpleNamespace(parallel_env=lambda **kw: _Calm(**kw),
                                    env=lambda **kw: wrappers.OrderEnforcingWrapper(parallel_to_aec(_Calm(**kw))))


def test_pettingzoo_api_tests():
    parallel_api_test(formation_tracking_v0.parallel_env(**FAST), num_cycles=30)
    parallel_seed_test(lambda: formation_tracking_v0.parallel_env(**FAST), num_cycles=20)
    api_test(formation_tracking_v0.env(**FAST), num_cycles=20)
    max_cycles_test(CALM_MODULE)


class _Small(FormationTrackingEnv):
    metadata = {**FormationTrackingEnv.metadata, "render_modes": ["rgb_array"]}


def test_pettingzoo_render_test_headless():
    # render_test reads the metadata from an env built with render_mode="human"; headless, our
    # metadata lists only rgb_array, so that first build must not open a GUI.
    def make(render_mode=None):
        par = _Small(render_mode=None if render_mode == "human" else render_mode, render_size=(96, 72), **{**FAST, "max_steps": 3})
        return parallel_to_aec(par)

    render_test(make)


def test_human_mode_needs_a_display(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr("sys.platform", "linux")
    with pytest.raises(RuntimeError, match="display"):
        FormationTrackingEnv(render_mode="human", **FAST)


def test_gymnasium_and_sb3_checkers():
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    check_env(gymnasium.make(gym_uav_formation.ENV_ID, **FAST).unwrapped, skip_render_check=False)
    with pytest.warns(UserWarning):  # SB3 recommends flat observations; our policy handles the Dict
        sb3_check_env(FlatActionWrapper(gymnasium.make(gym_uav_formation.ENV_ID, **FAST)))


@pytest.mark.parametrize("dynamics", ["pybullet", "kinematic"])
def test_observations_lie_in_their_spaces_and_terms_sum(dynamics):
    env = FormationTrackingEnv(dynamics=dynamics, max_steps=8)
    rng = np.random.default_rng(0)
    obs, infos = env.reset(seed=0)
    prev_infos = infos
    while env.agents:
        for a, o in obs.items():
            space = env.observation_space(a)
            for k, v in o.items():
                assert v.dtype == space[k].dtype, k
            assert space.contains(o), a
        assert env.state_space.contains(env.state())
        live = list(env.agents)
        obs, rewards, terms, truncs, infos = env.step(random_actions(env, rng))
        assert set(rewards) == set(live)
        for a in live:
            t = infos[a]["reward_terms"]
            assert set(t) == {"r_f", "r_t", "r_o", "r_s", "r_z", "collision", "crash"}
            assert sum(t.values()) == pytest.approx(rewards[a], rel=1e-12, abs=1e-12)
            assert infos[a] is not prev_infos.get(a)
        prev_infos = infos
    last = next(iter(infos.values()))  # an agent alive at the final step
    assert "episode" in last
    ep = last["episode"]
    for key in ("tracking_error_m", "collision_rate_pct", "formation_error_pct", "min_uav_distance_m", "path_length_m"):
        assert key in ep
    assert ep["completed_pct"] == pytest.approx(100.0 * env.steps / min(env.max_steps, 180))
    assert ep["alive_pct"] == pytest.approx(100.0 * env.alive.mean())
    env.close()


def test_team_terms_shared_and_individual_terms_differ():
    env = FormationTrackingEnv(**FAST)
    env.reset(seed=1)
    rng = np.random.default_rng(1)
    _, _, _, _, infos = env.step(random_actions(env, rng))
    r_f = {round(i["reward_terms"]["r_f"], 12) for i in infos.values()}
    r_t = {round(i["reward_terms"]["r_t"], 12) for i in infos.values()}
    assert len(r_f) == 1 and len(r_t) == 1
    assert len({i["reward_terms"]["r_s"] for i in infos.values()}) > 1


def _episode(seed, **kw):
    env = FormationTrackingEnv(**{**FAST, "max_steps": 20, **kw})
    rng = np.random.default_rng(123)
    obs, _ = env.reset(seed=seed)
    trace = [obs]
    while env.agents:
        out = env.step(random_actions(env, rng))
        trace.append(out)
    env.close()
    return trace


def _equal(a, b):
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_equal(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return len(a) == len(b) and all(_equal(x, y) for x, y in zip(a, b))
    if isinstance(a, np.ndarray):
        return np.array_equal(a, b)
    return a == b or (isinstance(a, float) and np.isnan(a) and np.isnan(b))


@pytest.mark.parametrize("dynamics", ["kinematic", "pybullet"])
def test_whole_episode_determinism(dynamics):
    a, b = _episode(0, dynamics=dynamics, measurement_noise=0.3), _episode(0, dynamics=dynamics, measurement_noise=0.3)
    assert _equal(a, b)  # observations, rewards, terminations, truncations and infos
    c = _episode(1, dynamics=dynamics, measurement_noise=0.3)
    assert not _equal(a, c)


def test_reset_without_seed_continues_and_seed_replays():
    env = FormationTrackingEnv(**FAST)
    o0, _ = env.reset(seed=0)
    f0 = env.world.obstacles.data.copy()
    env.reset()
    assert not np.array_equal(env.world.obstacles.data, f0)
    o2, _ = env.reset(seed=0)
    np.testing.assert_array_equal(env.world.obstacles.data, f0)
    assert _equal(o0, o2)
    env.close()


def test_episode_metrics_count_the_contact_ticks_by_what_was_touched():
    """uav_0 flies through a cylinder (contacts not terminating): its ticks are the collision rate's numerator, all
    of them obstacle contacts."""
    probe = FormationTrackingEnv(num_uavs=4, formation="square", start_jitter=0.0, **FAST)
    probe.reset(seed=0)
    slot = probe.world.state.pos[0]
    probe.close()
    field = CylinderField.from_rows([(slot[0] + 3.0, slot[1], 0.4, 6.0)])
    env = FormationTrackingEnv(num_uavs=4, formation="square", obstacles=field, dynamics="kinematic", max_steps=12,
                               start_jitter=0.0)
    env.reset(seed=0)
    while env.agents:
        _, _, _, _, infos = env.step(straight(env))
    ep = next(iter(infos.values()))["episode"]
    ticks = 1 + env.steps * env.ticks_per_step  # the record starts with the reset's row
    assert ep["contact_ticks"] > 0
    assert ep["contact_ticks"] == round(ep["collision_rate_pct"] / 100.0 * ticks * env.num_uavs)
    assert ep["contact_ticks_obstacle"] == ep["contact_ticks"]
    assert ep["contact_ticks_uav"] == 0 and ep["contact_ticks_ground"] == 0
    env.reset(seed=0)  # the counts start again
    env.step(straight(env))
    assert env.episode_metrics()["contact_ticks_obstacle"] == 0
    env.close()


def test_agent_terminated_mid_episode_and_others_continue():
    probe = FormationTrackingEnv(num_uavs=4, formation="square", start_jitter=0.0, **FAST)
    probe.reset(seed=0)
    slot = probe.world.state.pos[0]
    probe.close()
    field = CylinderField.from_rows([(slot[0] + 3.0, slot[1], 0.4, 6.0)])  # right ahead of uav_0
    env = FormationTrackingEnv(num_uavs=4, formation="square", obstacles=field, collision_terminates=True,
                               dynamics="kinematic", max_steps=30, start_jitter=0.0)
    env.reset(seed=0)
    dead = None
    for _ in range(30):
        live = list(env.agents)
        _, rewards, terms, truncs, infos = env.step(straight(env))
        hit = [a for a in live if terms[a]]
        if hit:
            dead = hit[0]
            assert infos[dead]["crashed"] and infos[dead]["collision"]
            assert infos[dead]["reward_terms"]["crash"] == -50.0 * (30 - env.steps)  # the decisions it will miss
            assert infos[dead]["reward_terms"]["collision"] == -10.0
            assert all(infos[a]["reward_terms"]["crash"] == 0.0 for a in live if a != dead)
            break
    assert dead is not None
    assert dead not in env.agents and len(env.agents) == 3
    with pytest.raises(ValueError, match="terminated"):
        env.step({**straight(env), dead: {"primitive": 7, "refine": np.zeros(9, np.float32)}})
    live = list(env.agents)
    obs, *_ = env.step(straight(env))
    assert dead not in obs and set(obs) == set(live)  # the agents that acted get their observation
    # a dead UAV leaves the neighbour graph of the others
    assert all(obs[a]["mask"].sum() == len(env.agents) for a in env.agents)
    env.close()


def test_truncation_at_max_steps_and_course_end():
    env = FormationTrackingEnv(**{**FAST, "max_steps": 3})
    env.reset(seed=0)
    for k in range(3):
        _, _, terms, truncs, _ = env.step(straight(env))
    assert all(truncs.values()) and not any(terms.values()) and env.agents == []
    with pytest.raises(RuntimeError, match="reset"):
        env.step({})
    env = FormationTrackingEnv(dynamics="kinematic", target_kwargs={"course_length": 2.0}, max_steps=100)
    env.reset(seed=0)
    steps = 0
    while env.agents:
        env.step(straight(env))
        steps += 1
    assert steps == 4  # 2 m at 1 m/s in 0.5 s decisions
    env.close()


def test_bad_actions_raise_and_reach_nothing():
    env = FormationTrackingEnv(num_uavs=2, **FAST)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(straight(env))
    env.reset(seed=0)
    pos0, t0 = env.world.state.pos.copy(), env.world.time
    ok = {"primitive": 7, "refine": np.zeros(9, np.float32)}
    bad = [
        ({"uav_0": ok, "uav_1": ok, "uav_9": ok}, KeyError, "unknown agent"),
        ({"uav_0": ok}, KeyError, "missing"),
        ({"uav_0": ok, "uav_1": {"primitive": 7}}, ValueError, "keys"),
        ({"uav_0": ok, "uav_1": {"primitive": 15, "refine": np.zeros(9)}}, ValueError, r"\[0, 14\]"),
        ({"uav_0": ok, "uav_1": {"primitive": -1, "refine": np.zeros(9)}}, ValueError, r"\[0, 14\]"),
        ({"uav_0": ok, "uav_1": {"primitive": 2.5, "refine": np.zeros(9)}}, ValueError, "integer"),
        ({"uav_0": ok, "uav_1": {"primitive": 7, "refine": np.zeros(8)}}, ValueError, "shape"),
        ({"uav_0": ok, "uav_1": {"primitive": 7, "refine": np.full(9, np.nan)}}, ValueError, "NaN"),
        ({"uav_0": ok, "uav_1": {"primitive": 7, "refine": np.full(9, 1.5)}}, ValueError, r"\[-1, 1\]"),
        ([ok, ok], TypeError, "dict"),
    ]
    for actions, exc, msg in bad:
        with pytest.raises(exc, match=msg):
            env.step(actions)
    np.testing.assert_array_equal(env.world.state.pos, pos0)
    assert env.world.time == t0 and env.steps == 0
    env.step({"uav_0": ok, "uav_1": {"primitive": np.int64(3), "refine": np.ones(9)}})  # still usable
    env.close()


@pytest.mark.parametrize("kwargs,msg", [
    ({"num_uavs": 0}, "num_uavs"),
    ({"num_uavs": 4, "formation": np.zeros((3, 3))}, r"shape \(4, 3\)"),
    ({"num_obstacles": -5}, "num_obstacles"),
    ({"obstacle_density": "dense"}, "obstacle_density"),
    ({"num_obstacles": 10, "obstacle_density": "low"}, "at most one"),
    ({"scenario": "mars"}, "unknown scenario"),
    ({"decision_period": 0.51}, "control ticks"),
    ({"num_uavs": 20, "max_agents": 16}, "max_agents"),
    ({"sensing": "sonar"}, "sensing"),
    ({"measurement_noise": -1.0}, ">= 0"),
    ({"formation": "tetrahedron", "num_uavs": 5}, "tetrahedron"),
    ({"guidance_size_weight": -0.1}, "guidance_size_weight"),
    ({"guidance_size_weight": float("nan")}, "guidance_size_weight"),
    ({"guidance_size_weight": True}, "guidance_size_weight"),
    ({"guidance_size_scale": 0.0}, "guidance_size_scale"),
    ({"guidance_size_scale": float("inf")}, "guidance_size_scale"),
])
def test_impossible_configurations(kwargs, msg):
    with pytest.raises(ValueError, match=msg):
        FormationTrackingEnv(**{**FAST, **kwargs})


def test_pickling_and_several_envs():
    env = FormationTrackingEnv(num_uavs=3, **FAST)
    clone = pickle.loads(pickle.dumps(env))
    assert clone.num_uavs == 3 and clone.world.client_id != env.world.client_id
    o1, _ = env.reset(seed=4)
    o2, _ = clone.reset(seed=4)
    assert _equal(o1, o2)
    env.step(straight(env))
    assert clone.steps == 0  # independent
    r2 = clone.step(straight(clone))
    assert r2[1].keys() == set(clone.possible_agents)
    env.close()
    clone.close()


@pytest.mark.parametrize("scenario,n", [("letters", 12), ("letters", 18), ("switching", 4), ("cross-scale", 16), ("paper-low", 6)])
def test_scenarios(scenario, n):
    env = FormationTrackingEnv(scenario, num_uavs=n, dynamics="kinematic", sensing=None, max_steps=2)
    obs, _ = env.reset(seed=0)
    assert len(obs) == n and obs["uav_0"]["mask"].sum() == n
    assert env.observation_space("uav_0")["nodes"].shape[0] >= n
    env.step(straight(env))
    env.close()


def test_guidance_size_weight_adds_the_size_gradient_to_the_observed_gradient():
    from gym_uav_formation.formation import formation_gradient, size_error_and_gradient

    plain = FormationTrackingEnv(num_uavs=4, **FAST)
    sized = FormationTrackingEnv(num_uavs=4, guidance_size_weight=0.5, guidance_size_scale=1.7, **FAST)
    o_plain, _ = plain.reset(seed=3)
    o_sized, _ = sized.reset(seed=3)
    for _ in range(3):  # the same actions: the size weight changes what is observed, not the flight
        o_plain = plain.step(straight(plain))[0]
        o_sized = sized.step(straight(sized))[0]
    pos, tpl = sized.world.state.pos, sized.schedule.template_at(sized.time)
    np.testing.assert_array_equal(pos, plain.world.state.pos)
    lap, size = formation_gradient(pos, tpl), size_error_and_gradient(pos, 1.7 * tpl)[1]
    assert not np.allclose(size, size_error_and_gradient(pos, tpl)[1])  # the scale is the size asked for
    np.testing.assert_allclose(plain.formation_gradient(), lap)
    np.testing.assert_allclose(sized.formation_gradient(), lap + 0.5 * size)
    for a in sized.agents:  # the same vectors, rotated into the heading frame: the norms match
        g_plain, g_sized = o_plain[a]["self"][9:12], o_sized[a]["self"][9:12]
        i = sized.agent_index[a]
        assert np.linalg.norm(g_plain) == pytest.approx(np.linalg.norm(lap[i]), rel=1e-5, abs=1e-7)
        assert np.linalg.norm(g_sized) == pytest.approx(np.linalg.norm(lap[i] + 0.5 * size[i]), rel=1e-5, abs=1e-7)
        np.testing.assert_array_equal(o_plain[a]["nodes"][:, :6], o_sized[a]["nodes"][:, :6])
    plain.close()
    sized.close()


def test_switching_schedule_changes_the_template():
    env = FormationTrackingEnv("switching", **FAST)
    assert not np.allclose(env.schedule.template_at(0.0), env.schedule.template_at(25.0))
    assert list(env.schedule.switch_times)[:2] == [20.0, 40.0]
    env.close()


def test_gym_env_stacks_agents_and_uses_team_reward():
    env = gymnasium.make(gym_uav_formation.ENV_ID, num_uavs=3, **FAST)
    obs, info = env.reset(seed=0)
    assert obs["self"].shape == (3, 36) and obs["nodes"].shape == (3, 16, 10)
    act = {"primitive": np.array([7, 7, 7]), "refine": np.zeros((3, 9), np.float32)}
    obs, reward, term, trunc, info = env.step(act)
    per_agent = [i["reward_terms"] for i in info["agents"].values()]
    assert reward == pytest.approx(np.mean([sum(t.values()) for t in per_agent]))
    assert sum(info["reward_terms"].values()) == pytest.approx(reward)
    with pytest.raises(ValueError, match="shape"):
        env.step({"primitive": np.array([7, 7]), "refine": np.zeros((3, 9))})
    flat = FlatActionWrapper(env)
    a = np.zeros((3, 10), np.float32)
    a[:, 0] = [6.6, 20.0, -3.0]
    a[:, 1:] = 4.0
    mapped = flat.action(a)
    np.testing.assert_array_equal(mapped["primitive"], [7, 14, 0])
    assert mapped["refine"].max() == 1.0
    env.close()


def test_rgb_array_render():
    env = FormationTrackingEnv(render_mode="rgb_array", render_size=(160, 120), **FAST)
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (120, 160, 3) and frame.dtype == np.uint8
    env.step(straight(env))
    assert not np.array_equal(env.render(), frame)
    env.close()


def test_run_episode_writes_video_and_plot(tmp_path):
    import cv2
    import imageio.v3 as iio

    from gym_uav_formation.envs.recording import run_episode

    env = FormationTrackingEnv(render_mode="rgb_array", render_size=(96, 72), **{**FAST, "max_steps": 6})
    metrics = run_episode(env, lambda e, o: straight(e), seed=0, video=[tmp_path / "ep.mp4", tmp_path / "ep.gif"],
                          plot=tmp_path / "ep.png")
    env.close()
    assert metrics["duration_s"] == pytest.approx(3.0)
    cap = cv2.VideoCapture(str(tmp_path / "ep.mp4"))
    frames = 0
    while cap.read()[0]:
        frames += 1
    assert frames == 6
    assert len(iio.imread(tmp_path / "ep.gif", index=None)) <= 6  # Pillow merges identical frames
    assert cv2.imread(str(tmp_path / "ep.png")) is not None
    with pytest.raises(ValueError, match="rgb_array"):
        run_episode(FormationTrackingEnv(**FAST), lambda e, o: straight(e), video=[tmp_path / "x.mp4"])


def test_run_episode_example(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    script = Path(__file__).resolve().parents[1] / "examples" / "run_episode.py"
    res = subprocess.run([sys.executable, str(script), "--dynamics", "kinematic", "--max-steps", "3", "--size", "96x72",
                          "--out", str(tmp_path)], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert "tracking_error_m" in res.stdout and (tmp_path / "episode.mp4").stat().st_size > 0


@pytest.mark.parametrize("cause", ["ground", "bounds"])
def test_uav_that_cannot_fly_is_terminated(cause):
    from gym_uav_formation.sim.obstacles import FieldConfig

    kw = {"min_altitude": 0.5} if cause == "ground" else {"field_config": FieldConfig(area=(0.0, -5.0, 12.0, 5.0)), "bounds_margin": 0.0}
    env = FormationTrackingEnv(num_uavs=3, obstacles="none", max_steps=30, dynamics="kinematic", **kw)
    env.reset(seed=0)
    primitive = 6 if cause == "ground" else 7  # 6: straight ahead, 20 deg down; 7: straight ahead, level
    for _ in range(30):
        live = list(env.agents)
        _, _, terms, _, infos = env.step({a: {"primitive": primitive, "refine": CRUISE} for a in live})
        if any(terms.values()):
            break
    dead = [env.agent_index[a] for a in live if terms[a]]
    assert dead and all(infos[a]["crashed"] for a in live if terms[a])
    pos = env.world.state.pos[dead]
    if cause == "ground":
        assert np.all(pos[:, 2] < 0.5)
    else:
        assert np.all(pos[:, 0] > 12.0)
    assert env.episode_metrics()["alive_pct"] == pytest.approx(100.0 * (3 - len(dead)) / 3)
    env.close()


def test_unbounded_course_runs_to_max_steps():
    """A target with an infinite course (allowed by SinusoidTarget) is truncated by max_steps alone."""
    from gym_uav_formation.target import SinusoidTarget

    env = FormationTrackingEnv("paper-low", target=SinusoidTarget(course_length=float("inf")), dynamics="kinematic",
                               sensing=None, max_steps=3)
    env.reset(seed=0)
    for _ in range(3):
        _, _, terms, truncs, infos = env.step({a: {"primitive": 7, "refine": np.zeros(9, np.float32)} for a in env.agents})
    assert all(truncs.values()) and not env.agents
    assert next(iter(infos.values()))["episode"]["completed_pct"] == pytest.approx(100.0)
    env.close()
