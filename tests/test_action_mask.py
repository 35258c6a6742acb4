"""The primitive mask (gym_uav_formation.action_mask): a pure rule on one agent's observation."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gym_uav_formation.action_mask import (MaskConfig, mask_from_clearance, nominal_paths, nominal_refinements,
                                           observation_mask, observations_mask, primitive_clearances, primitive_mask)
from gym_uav_formation.planning import PrimitiveLibrary, RefinementBounds, plan_primitives, resolve_limits
from gym_uav_formation.sensing import SensorConfig
from gym_uav_formation.sim.crazyflie import load_crazyflie

FIXTURE = Path(__file__).parent / "data" / "mask_observation.npz"
CFG = SensorConfig()
LIB = PrimitiveLibrary()
PARAMS = load_crazyflie()
BOUNDS = RefinementBounds.from_params(library=LIB, limits=resolve_limits(PARAMS))


def _open_map(n: int = 1) -> np.ndarray:
    """Voxel maps of an empty window: depth 1 (nothing within 5 m), everything known."""
    vox = np.zeros((n,) + CFG.image_shape, np.float32)
    vox[:, 0] = 1.0
    vox[:, 2] = 1.0
    return vox


def test_mask_from_a_saved_observation_in_a_process_without_an_env():
    code = f"""
import json, sys
import numpy as np
from gym_uav_formation.action_mask import observation_mask
data = np.load({str(FIXTURE)!r})
obs = {{k: data[k] for k in ("self", "voxels", "nodes", "mask")}}
mask = observation_mask(obs)
print(json.dumps({{"mask": mask.tolist(), "saved": data["primitive_mask"].tolist(),
                  "env_loaded": "gym_uav_formation.envs.formation_tracking" in sys.modules}}))
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    got = json.loads(out.strip().splitlines()[-1])
    assert got["env_loaded"] is False
    assert got["mask"] == got["saved"]
    assert 0 < sum(got["mask"]) < 15  # the fixture closes some primitives and keeps some open


def test_nominal_path_is_the_planners_reference_where_it_keeps_the_nominal_duration():
    rng = np.random.default_rng(0)
    vel = np.concatenate([np.zeros((1, 3)), rng.uniform(-1.5, 3.0, (7, 3)) * [1, 0.5, 0.3]])
    times = np.linspace(0.1, 1.0, 10)
    paths = nominal_paths(vel, times, library=LIB, bounds=BOUNDS, params=PARAMS)  # (N, P, S, 3)
    u = nominal_refinements(vel, LIB, BOUNDS)
    n, p = u.shape[:2]
    traj, info = plan_primitives(np.zeros((n * p, 3)), np.repeat(vel, p, axis=0), np.zeros((n * p, 3)),
                                 np.tile(np.arange(p), n), u.reshape(-1, 9), np.zeros(n * p), PARAMS, library=LIB,
                                 bounds=BOUNDS, return_info=True)
    kept = (info["level"] == 0) & np.isclose(traj.durations, info["duration_nominal"])
    assert kept.mean() > 0.5  # most nominal segments are feasible at T0
    ref = traj.evaluate(times).transpose(1, 0, 2).reshape(n, p, len(times), 3)
    np.testing.assert_allclose(paths.reshape(n * p, -1, 3)[kept], ref.reshape(n * p, -1, 3)[kept], atol=1e-9)


def test_the_masks_closed_form_paths_equal_the_quintic_paths():
    # primitive_clearances uses the Hermite form (_hermite_paths); nominal_paths is the quintic reference
    from gym_uav_formation.action_mask import _common_radius, _hermite_paths, _limits

    rng = np.random.default_rng(3)
    vel = np.concatenate([np.zeros((1, 3)), [[0.3, 0, 0]], rng.normal(0, 2.5, (60, 3)), rng.normal(0, 12, (8, 3))])
    times = np.linspace(0.2, 2.0, 10)
    radius = _common_radius(LIB)
    assert radius == pytest.approx(LIB.radius)
    for cruise in (0.0, 1.0):
        ref = nominal_paths(vel, times, library=LIB, bounds=BOUNDS, params=PARAMS, cruise_speed=cruise)
        got = _hermite_paths(vel, times, library=LIB, bounds=BOUNDS, limits=_limits(PARAMS), cruise_speed=cruise,
                             radius=radius)
        assert np.all(np.isfinite(got))  # hover to hover included (cruise 0: the 30 s segment)
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-11)


def test_the_fixture_clearances_equal_the_quintic_reference():
    from gym_uav_formation.shield import path_clearance

    data = np.load(FIXTURE)
    cfg = MaskConfig(horizon=2.0)
    times = np.linspace(cfg.horizon / cfg.samples, cfg.horizon, cfg.samples)
    vel, vox = data["self"][None, :3].astype(np.float64), data["voxels"][None]
    pts = nominal_paths(vel, times, library=LIB, bounds=BOUNDS, params=resolve_limits(None))
    ref = path_clearance(pts, times, vox, margin=cfg.margin, config=CFG, neighbours=data["nodes"][None, 1:].astype(np.float64),
                         neighbour_mask=data["mask"][None, 1:], neighbour_margin=cfg.neighbour_margin,
                         neighbour_horizon=cfg.neighbour_horizon)
    got = primitive_clearances(vel, vox, data["nodes"][None], data["mask"][None], config=cfg)
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-9)


def test_nominal_refinement_keeps_the_pace_and_turns_to_the_primitive():
    vel = np.array([[2.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    u = nominal_refinements(vel, LIB, BOUNDS, cruise_speed=1.0)
    assert np.all(u[..., :3] == 0) and np.all(u[..., 6:] == 0)
    speed = np.linalg.norm(u[..., 3:6], axis=-1) * BOUNDS.max_speed
    np.testing.assert_allclose(speed[0], 2.0)
    np.testing.assert_allclose(speed[1], 1.0)  # from hover: the cruise speed
    ends = LIB.local_endpoints()
    cos = np.einsum("pk,pk->p", u[0, :, 3:6], ends) / (np.linalg.norm(u[0, :, 3:6], axis=1) * np.linalg.norm(ends, axis=1))
    np.testing.assert_allclose(cos, 1.0)


def test_open_window_allows_everything_and_an_obstacle_ahead_left_closes_the_left_turns():
    vel = np.array([[3.0, 0.0, 0.0]])
    assert primitive_mask(vel, _open_map()).tolist() == [[1] * 15]
    vox = _open_map()
    vox[0, 0, :, 38:47] = 1.2 / CFG.depth  # a face 1.2 m ahead, from y = 0.3 m to 1.2 m (left of the heading)
    for speed in (1.0, 2.0):
        mask = primitive_mask(np.array([[speed, 0.0, 0.0]]), vox)[0]
        azimuth = LIB.angles(np.arange(15))[1]
        np.testing.assert_array_equal(mask[azimuth > 0.1], 0)  # every left turn
        np.testing.assert_array_equal(mask[azimuth < -0.1], 1)  # every right turn


def test_the_far_face_closes_fast_forward_primitives_unless_open():
    """2 s at 3 m/s ends past the window's eroded far face (4.7 m): closed by default, open with open_far_face;
    a face 3 m ahead closes the straight primitive either way."""
    vel, straight = np.array([[3.0, 0.0, 0.0]]), int(np.argmin(np.abs(LIB.angles(np.arange(15))).sum(axis=0)))
    wall, opened = MaskConfig(horizon=2.0), MaskConfig(horizon=2.0, open_far_face=True)
    assert primitive_mask(vel, _open_map(), config=wall)[0, straight] == 0
    assert primitive_mask(vel, _open_map(), config=opened).tolist() == [[1] * 15]
    vox = _open_map()
    vox[0, 0, 20:30, 45:55] = 3.0 / CFG.depth  # a face 3 m ahead, across the heading
    for cfg in (wall, opened):
        assert primitive_mask(vel, vox, config=cfg)[0, straight] == 0


def test_a_mask_is_never_empty_and_keeps_the_clearest():
    clear = np.array([[-3.0, -0.5, -2.0], [1.0, -1.0, 0.5]])
    np.testing.assert_array_equal(mask_from_clearance(clear), [[0, 1, 0], [1, 0, 1]])
    vel = np.array([[3.0, 0.0, 0.0]])
    vox = _open_map()
    vox[0, 0] = 0.1 / CFG.depth  # an obstacle face 0.1 m ahead everywhere
    clear = primitive_clearances(vel, vox)
    mask = primitive_mask(vel, vox)[0]
    assert (clear <= 0).all() and mask.sum() == 1 and mask[np.argmax(clear[0])] == 1


def _ground_map(altitude: float) -> np.ndarray:
    """An empty window over flat ground ``altitude`` metres below the UAV (the sensor's below-ground rows)."""
    vox = _open_map()
    below = 2.5 - (np.arange(CFG.nz) + 0.5) * CFG.resolution + altitude < 0  # window rows under z = 0
    vox[0, 0, below], vox[0, 1, below], vox[0, 2, below] = 0.0, 1.0, 1.0 / CFG.nx
    return vox


def test_fallback_tolerance_lets_the_policy_choose_among_the_tied_clearest():
    clear = np.array([[-1.0, -1.0, -1.05, -2.0], [-1.0, 0.5, -1.0, -1.0]])
    np.testing.assert_array_equal(mask_from_clearance(clear), [[1, 0, 0, 0], [0, 1, 0, 0]])
    np.testing.assert_array_equal(mask_from_clearance(clear, 0.0), [[1, 1, 0, 0], [0, 1, 0, 0]])
    np.testing.assert_array_equal(mask_from_clearance(clear, 0.1), [[1, 1, 1, 0], [0, 1, 0, 0]])
    # a UAV 0.5 m up, descending at 0.5 m/s: every nominal path enters the eroded ground, and the
    # widest turns do so at the same x (worst clearance -margin - x, tied)
    vel, vox = np.array([[0.64, 0.0, -0.5]]), _ground_map(0.5)
    base = MaskConfig(horizon=2.0, open_far_face=True)
    clear = primitive_clearances(vel, vox, config=base)[0]
    assert (clear < 0).all()
    tied = np.flatnonzero(clear == clear.max())
    assert len(tied) > 1
    old = primitive_mask(vel, vox, config=base)[0]
    assert np.flatnonzero(old).tolist() == [tied[0]]  # the lowest index of the tie: a diving primitive
    assert LIB.local_endpoints()[tied[0], 2] < 0
    ties = primitive_mask(vel, vox, config=MaskConfig(horizon=2.0, open_far_face=True, fallback_tolerance=0.0))[0]
    assert np.flatnonzero(ties).tolist() == tied.tolist()
    assert (LIB.local_endpoints()[tied, 2] > 0).any()  # a climb among them
    near = primitive_mask(vel, vox, config=MaskConfig(horizon=2.0, open_far_face=True, fallback_tolerance=0.1))[0]
    assert np.all(near >= ties) and np.array_equal(near.astype(bool), clear >= clear.max() - 0.1)
    # where a primitive is clear the tolerance changes nothing
    assert np.array_equal(primitive_mask(vel, _open_map(), config=MaskConfig(fallback_tolerance=0.1)),
                          primitive_mask(vel, _open_map()))
    for bad in (-0.1, float("nan"), float("inf"), True):
        with pytest.raises(ValueError, match="fallback_tolerance"):
            MaskConfig(fallback_tolerance=bad)


def test_neighbours_within_the_margin_close_primitives():
    vel = np.array([[1.0, 0.0, 0.0]])
    nodes = np.zeros((1, 4, 10))
    nodes[0, 1, :3] = [0.8, 0.0, 0.0]  # a hovering UAV 0.8 m ahead: 0.5 s at <= 1 m/s ends 0.3-0.4 m from it
    node_mask = np.array([[1.0, 1.0, 0.0, 0.0]])
    clear = primitive_clearances(vel, _open_map(), nodes, node_mask)[0]
    assert -0.1 - 1e-9 <= clear.max() < 0  # closest approach minus the 0.4 m margin
    assert primitive_mask(vel, _open_map(), nodes, node_mask)[0].sum() == 1
    beside = nodes.copy()
    beside[0, 1, :3] = [1.0, 0.6, 0.0]
    assert primitive_mask(vel, _open_map(), beside, node_mask)[0].all()
    # padding rows are not UAVs, and neighbours=False ignores the real ones
    assert primitive_mask(vel, _open_map(), nodes, np.array([[1.0, 0.0, 0.0, 0.0]]))[0].all()
    assert primitive_mask(vel, _open_map(), nodes, node_mask, config=MaskConfig(neighbours=False))[0].all()


def test_blind_map_checks_neighbours_only():
    vel = np.array([[3.0, 0.0, 0.0]])
    blind = np.zeros((1,) + CFG.image_shape, np.float32)
    assert primitive_mask(vel, blind)[0].all()


def test_bad_input_is_rejected_with_a_clear_error():
    with pytest.raises(ValueError, match="velocity must be"):
        primitive_mask(np.zeros((2, 3)), _open_map(1))
    with pytest.raises(ValueError, match="finite"):
        primitive_mask(np.array([[np.nan, 0, 0]]), _open_map())
    with pytest.raises(KeyError, match="voxels"):
        observation_mask({"self": np.zeros(36), "nodes": np.zeros((16, 10)), "mask": np.zeros(16)})
    for bad in (dict(horizon=0.0), dict(margin=-1.0), dict(samples=1), dict(cruise_speed=np.inf)):
        with pytest.raises(ValueError, match="MaskConfig"):
            MaskConfig(**bad)


def test_env_mask_matches_the_pure_function_and_can_be_turned_off():
    from gym_uav_formation.envs import FormationTrackingEnv

    env = FormationTrackingEnv("paper-high", num_uavs=4, dynamics="kinematic", max_steps=8)
    obs, _ = env.reset(seed=101)
    for _ in range(4):
        obs, *_ = env.step({a: {"primitive": 7, "refine": np.r_[0, 0, 0, 0.3, 0, 0, 0, 0, 0]} for a in env.agents})
    for o in obs.values():
        assert o["primitive_mask"].dtype == np.int8 and env.observation_space("uav_0")["primitive_mask"].contains(o["primitive_mask"])
        np.testing.assert_array_equal(o["primitive_mask"], observation_mask(o, params=env.world.params, **env.planner_kwargs))
    # and the env's own keywords reproduce it for all agents at once
    np.testing.assert_array_equal(np.stack([o["primitive_mask"] for o in obs.values()]),
                                  observations_mask(list(obs.values()), **env.mask_kwargs))
    env.close()
    off = FormationTrackingEnv("paper-low", num_uavs=2, dynamics="kinematic", max_steps=2, primitive_mask=False)
    obs, _ = off.reset(seed=0)
    assert "primitive_mask" not in obs["uav_0"] and "primitive_mask" not in off.observation_space("uav_0").spaces
    off.close()
    with pytest.raises(TypeError, match="MaskConfig"):
        FormationTrackingEnv("paper-low", num_uavs=2, dynamics="kinematic", mask_config={"horizon": 1.0})


def test_brake_where_boxed_in_replaces_exactly_the_rows_without_a_clear_primitive():
    from gym_uav_formation.action_mask import BRAKE_REFINEMENT, boxed_in, brake_where_boxed_in

    clearance = np.array([[-0.1, -2.0, 0.0], [-1.0, 0.05, -3.0], [0.4, 0.3, 0.2]])
    refine = np.full((3, 9), 0.5, dtype=np.float32)
    got = brake_where_boxed_in(refine, boxed_in(clearance))
    np.testing.assert_array_equal(boxed_in(clearance), [True, False, False])  # 0.0 is not clear (mask_from_clearance)
    np.testing.assert_array_equal(got[0], BRAKE_REFINEMENT)
    np.testing.assert_array_equal(got[1:], refine[1:])
    assert (refine == 0.5).all() and got.dtype == np.float32  # the input is not changed
    assert BRAKE_REFINEMENT[0] == -1.0 and not BRAKE_REFINEMENT[1:].any()  # shortest distance, on axis, at rest
    with pytest.raises(ValueError, match="refine must be"):
        brake_where_boxed_in(refine[:2], boxed_in(clearance))
    with pytest.raises(TypeError, match="fallback_brake"):
        MaskConfig(fallback_brake=1)


def test_env_flies_the_brake_where_its_mask_is_empty_and_only_there():
    """A margin wider than the window closes every primitive, so every UAV is boxed in and brakes; by default it does not."""
    from gym_uav_formation.action_mask import BRAKE_REFINEMENT
    from gym_uav_formation.envs import FormationTrackingEnv

    kw = dict(scenario="paper-low", num_uavs=3, obstacles="none", dynamics="kinematic", max_steps=6)
    refine = np.linspace(-0.9, 0.9, 9).astype(np.float32)
    flown = {}
    for brake, margin in ((True, 20.0), (False, 20.0), (True, 0.3)):
        env = FormationTrackingEnv(**kw, mask_config=MaskConfig(margin=margin, fallback_brake=brake))
        obs, _ = env.reset(seed=3)
        boxed = [not obs[a]["primitive_mask"].all() and obs[a]["primitive_mask"].sum() <= 1 for a in env.agents]
        _, _, _, _, infos = env.step({a: {"primitive": int(np.argmax(obs[a]["primitive_mask"])), "refine": refine}
                                      for a in env.agents})
        flown[brake, margin] = (env.prev_action[:, 15:].copy(), [infos[a]["braked"] for a in infos], boxed)
        env.close()
    got, braked, boxed = flown[True, 20.0]
    assert all(boxed) and all(braked)
    np.testing.assert_allclose(got, np.broadcast_to(BRAKE_REFINEMENT, got.shape))
    got, braked, _ = flown[False, 20.0]  # the same empty mask, brake off: the action's refinement is flown
    assert not any(braked)
    np.testing.assert_allclose(got, np.broadcast_to(refine, got.shape), atol=1e-6)
    got, braked, boxed = flown[True, 0.3]  # an empty field with the usual margin: nothing to brake for
    assert not any(boxed) and not any(braked)
    np.testing.assert_allclose(got, np.broadcast_to(refine, got.shape), atol=1e-6)
    with pytest.raises(ValueError, match="primitive_mask=True"):
        FormationTrackingEnv(**kw, primitive_mask=False, mask_config=MaskConfig(fallback_brake=True))
