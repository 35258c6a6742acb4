"""The evaluation harness: episodes, determinism across workers, tables, provenance, figures, Fig. 7 maths."""

import csv
import json
import textwrap

import cv2
import numpy as np
import pytest

import gym_uav_formation
from gym_uav_formation.formation import make_definition
from gym_uav_formation.harness import EvalConfig, evaluate, run_episode_job, table_rows, write_provenance, write_table
from gym_uav_formation.harness.figures import bar_chart, trajectory_figure
from gym_uav_formation.harness.formation_defs import DEFINITION_NAMES, desired_configuration
from gym_uav_formation.harness.tables import TABLE_I_COLUMNS


def tiny(**kw) -> EvalConfig:
    base = dict(scenario="paper-low", controller="random", seeds=[0, 1], num_uavs=3, dynamics="kinematic", max_steps=4,
                workers=1, env_kwargs={"sensing": None})
    return EvalConfig(**{**base, **kw})


def test_episode_job_returns_metrics_and_trajectory():
    r = run_episode_job(tiny(controller="fly-at-target"), seed=5)
    assert r["seed"] == 5 and r["num_uavs"] == 3 and r["steps"] == 4 and r["label"] == "fly-at-target"
    assert set(TABLE_I_COLUMNS) <= set(r["metrics"])
    tr = r["trajectory"]
    assert tr["positions"].shape == (17, 3, 3) and tr["times"].shape == (17,) and tr["targets"].shape == (17, 3)
    assert tr["obstacles"].shape[1] == 4 and len(tr["area"]) == 4


def test_parallel_workers_give_the_same_metrics_as_in_process():
    serial = evaluate(tiny(seeds=[0, 1, 2]), progress=False)
    parallel = evaluate(tiny(seeds=[0, 1, 2], workers=2), progress=False)
    assert [r["seed"] for r in parallel] == [0, 1, 2]
    for a, b in zip(serial, parallel):
        assert a["metrics"] == b["metrics"]
        np.testing.assert_array_equal(a["trajectory"]["positions"], b["trajectory"]["positions"])
    assert serial[0]["metrics"] != serial[1]["metrics"]  # the seeds matter


def test_default_workers_and_bad_configs():
    assert tiny(workers=None, seeds=[0]).resolved_workers() == 1
    with pytest.raises(ValueError, match="unknown scenario 'nope'"):
        evaluate(tiny(scenario="nope"), progress=False)
    with pytest.raises(ValueError, match="unknown controller"):
        evaluate(tiny(controller="nope"), progress=False)
    with pytest.raises(ValueError, match="dynamics"):
        evaluate(tiny(dynamics="warp"), progress=False)


def test_a_misbehaving_controller_is_named_before_the_env_sees_it(tmp_path, monkeypatch):
    (tmp_path / "bad_ctrl_mod.py").write_text(textwrap.dedent("""
        import numpy as np
        class Short:
            def reset(self, env_info): pass
            def act(self, obs): return {a: {"primitive": 0, "refine": np.zeros(3)} for a in obs}
    """))
    monkeypatch.syspath_prepend(str(tmp_path))
    with pytest.raises(ValueError, match=r"controller 'shorty' returned refine of shape \(3,\) for uav_0, expected \(9,\)"):
        evaluate(tiny(controller="bad_ctrl_mod:Short", label="shorty"), progress=False)


def test_tables_and_provenance(tmp_path):
    cfg = tiny(controller="fly-at-target")
    results = evaluate(cfg, progress=False)
    rows = table_rows({"fly-at-target": results, "again": results})
    assert rows[0]["episodes"] == 2 and rows[0]["seeds"] == [0, 1]
    files = write_table(tmp_path / "t", {"paper-low": rows}, cfg, title="T")
    md = files["markdown"].read_text()
    assert all(h in md for h in TABLE_I_COLUMNS.values()) and "| fly-at-target | 2 |" in md and " ± " in md
    lines = list(csv.DictReader(files["csv"].open()))
    assert [ln["controller"] for ln in lines] == ["fly-at-target", "again"]
    assert {f"{k}_{s}" for k in TABLE_I_COLUMNS for s in ("mean", "std")} <= set(lines[0])
    assert float(lines[0]["tracking_error_m_mean"]) == pytest.approx(rows[0]["tracking_error_m"]["mean"], rel=1e-5)
    prov = json.loads(files["provenance"].read_text())
    assert files["provenance"].name == "t.provenance.json"
    assert prov["seeds"] == [0, 1] and prov["gym_uav_formation_version"] == gym_uav_formation.__version__
    assert prov["config"]["controller"] == "fly-at-target" and prov["numpy"] == np.__version__
    assert {"python", "date", "platform"} <= set(prov)
    many = json.loads(write_provenance(tmp_path / "p.json", [cfg, tiny(seeds=[1, 4])]).read_text())
    assert many["seeds"] == [0, 1, 4] and len(many["config"]) == 2


def test_figures(tmp_path):
    results = evaluate(tiny(seeds=[0]), progress=False)
    tr = results[0]["trajectory"]
    one = cv2.imread(str(trajectory_figure(tmp_path / "one.png", [("a", tr)])))
    three = cv2.imread(str(trajectory_figure(tmp_path / "three.png", [("a", tr), ("b", tr), ("c", tr)])))
    assert three.shape[0] > 2.5 * one.shape[0]  # a wide field: panels stacked
    img = cv2.imread(str(bar_chart(tmp_path / "bars.png", ["x", "y"], {"m1": ([1.0, 2.0], [0.1, 0.2]),
                                                                         "m2": ([np.nan, np.inf], [0.0, 0.0])}, title="t")))
    assert img is not None and img.shape[1] > 700


@pytest.mark.parametrize("name", DEFINITION_NAMES)
def test_desired_configuration_has_zero_error_under_its_definition(name):
    rng = np.random.default_rng(0)
    template = np.column_stack([rng.normal(size=(5, 2)) * 2, np.zeros(5)])
    template -= template.mean(axis=0)
    positions = rng.normal(size=(5, 3)) * 2 + [10, 0, 1.5]
    target = np.array([10.5, 0.2, 1.5])
    slots = desired_configuration(name, positions, template, target, anchor=target)
    d = make_definition(name, template)
    assert d.error(slots, target) == pytest.approx(0.0, abs=1e-9)
    assert slots.mean(axis=0) == pytest.approx(target)
    np.testing.assert_allclose(slots[:, 2], 1.5)  # fits stay in the horizontal plane


def test_freer_definitions_ask_for_less_motion():
    rng = np.random.default_rng(1)
    template = np.column_stack([rng.normal(size=(6, 2)) * 2, np.zeros(6)])
    template -= template.mean(axis=0)
    angle = 1.0
    rot = np.array([[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]])
    positions = 1.5 * template @ rot.T + rng.normal(size=(6, 3)) * [0.1, 0.1, 0] + [3, 0, 0]
    anchor = positions.mean(axis=0)
    motion = {n: np.sum((desired_configuration(n, positions, template, anchor, anchor) - positions) ** 2)
              for n in DEFINITION_NAMES}
    assert motion["graph"] < motion["distance"] < motion["displacement"] <= motion["position"] + 1e-9
