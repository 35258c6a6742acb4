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
from gym_uav_formation.harness.figures import bar_chart, bar_chart_figure, trajectory_figure, trajectory_panels_figure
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


def _ink(img: np.ndarray) -> float:
    """Fraction of pixels that are not white (a blank PNG has 0)."""
    return float((img < 245).any(axis=2).mean())


def _tick_labels(ax, axis: str) -> list[str]:
    ax.figure.canvas.draw()  # tick label texts are filled in when drawn
    ticks = ax.get_xticklabels() if axis == "x" else ax.get_yticklabels()
    return [t.get_text() for t in ticks if t.get_visible() and t.get_text()]


def test_figures(tmp_path):
    results = evaluate(tiny(seeds=[0]), progress=False)
    tr = results[0]["trajectory"]
    one = cv2.imread(str(trajectory_figure(tmp_path / "one.png", [("a", tr)])))
    three = cv2.imread(str(trajectory_figure(tmp_path / "three.png", [("a", tr), ("b", tr), ("c", tr)])))
    assert 600 < one.shape[1] < 2500 and 250 < one.shape[0] < 1000
    assert three.shape[0] > 2.5 * one.shape[0]  # a wide field: panels stacked
    assert 0.02 < _ink(one) < 0.6 and 0.02 < _ink(three) < 0.6
    img = cv2.imread(str(bar_chart(tmp_path / "bars.png", ["x", "y"], {"m1": ([1.0, 2.0], [0.1, 0.2]),
                                                                         "m2": ([np.nan, np.inf], [0.0, 0.0])}, title="t")))
    assert img is not None and 700 < img.shape[1] < 2000 and 200 < img.shape[0] < 800
    assert _ink(img) > 0.02
    assert np.any(np.abs(img.astype(int) - [180, 119, 31]).max(axis=2) < 8)  # tab10 blue bars (BGR)


def test_trajectory_panels_have_labelled_axes_obstacles_paths_and_a_legend():
    from matplotlib.collections import PatchCollection

    tr = evaluate(tiny(seeds=[0]), progress=False)[0]["trajectory"]
    fig = trajectory_panels_figure([("a (seed 0)", tr), ("b (seed 0)", tr)])
    axes = [ax for ax in fig.axes if ax.get_visible()]
    assert [ax.get_title() for ax in axes] == ["a (seed 0)", "b (seed 0)"]
    n_obs, n_uav = len(tr["obstacles"]), tr["positions"].shape[1]
    assert n_obs > 0
    for ax in axes:
        assert ax.get_xlabel() == "x [m]" and ax.get_ylabel() == "y [m]" and ax.get_aspect() == 1.0
        assert len(_tick_labels(ax, "x")) >= 3 and len(_tick_labels(ax, "y")) >= 3
        circles = [c for c in ax.collections if isinstance(c, PatchCollection)]
        assert len(circles) == 1 and len(circles[0].get_paths()) == n_obs  # one circle per cylinder
        lines = ax.get_lines()
        assert len(lines) == n_uav + 1 and lines[0].get_linestyle() == "--"  # the target, then one path per UAV
        np.testing.assert_allclose(lines[0].get_xydata(), tr["targets"][:, :2])
        np.testing.assert_allclose(lines[1].get_xydata(), tr["positions"][:, 0, :2])
        assert len({ln.get_color() for ln in lines[1:]}) == n_uav  # a colour per UAV
        markers = [c for c in ax.collections if not isinstance(c, PatchCollection)]
        np.testing.assert_allclose(markers[0].get_offsets(), tr["positions"][0, :, :2])  # start
        np.testing.assert_allclose(markers[1].get_offsets(), tr["positions"][-1, :, :2])  # end
    assert axes[0].get_xlim() == axes[1].get_xlim()  # a shared area, so panels compare directly
    legend = [t.get_text() for t in fig.legends[0].get_texts()]
    assert legend == ["obstacle (cylinder)", "target path", "UAV 0", "UAV 1", "UAV 2", "start", "end"]


def test_bar_chart_figure_labels_axes_and_draws_mean_and_std():
    metrics = {"Tra. Err. (m)": ([1.0, 2.0, 0.5], [0.1, 0.2, 0.0]), "Col. Rate (%)": ([np.nan, 3.0, np.inf], [0.0, 1.0, 0.0])}
    fig = bar_chart_figure(["N=3*", "N=5", "N=8"], metrics, title="cross-scale", xlabel="setting")
    axes = [ax for ax in fig.axes if ax.get_visible()]
    assert [ax.get_ylabel() for ax in axes] == list(metrics)
    assert fig.get_suptitle() == "cross-scale"
    for ax in axes:
        assert ax.get_xlabel() == "setting"
        assert _tick_labels(ax, "x") == ["N=3*", "N=5", "N=8"]
        assert len(_tick_labels(ax, "y")) >= 3
    heights = [[p.get_height() for p in ax.patches] for ax in axes]
    assert heights == [[1.0, 2.0, 0.5], [0.0, 3.0, 0.0]]  # a non-finite mean draws no bar ...
    assert "n/a" in [t.get_text() for t in axes[1].texts]  # ... and says so
    assert axes[0].get_legend().get_texts()[0].get_text() == "mean ± 1 std"
    with pytest.raises(ValueError, match="no metrics"):
        bar_chart_figure(["a"], {})


def test_plot_topdown_writes_a_labelled_equal_aspect_png(tmp_path):
    from matplotlib.collections import PatchCollection

    from gym_uav_formation.plotting import plot_topdown, topdown_figure, uav_colours
    from gym_uav_formation.sim.obstacles import CylinderField

    field = CylinderField(np.array([[30.0, 5.0, 1.0, 3.0], [60.0, -8.0, 2.0, 3.0]]))
    times = np.linspace(0.0, 20.0, 81)
    positions = np.stack([np.column_stack([5 + 4 * times, np.full_like(times, i - 1.0), np.full_like(times, 1.5)])
                          for i in range(3)], axis=1)
    area = (0.0, -20.0, 100.0, 20.0)
    img = cv2.imread(str(plot_topdown(tmp_path / "sub" / "top.png", field, times, positions, positions.mean(1),
                                      area=area, title="three UAVs")))
    assert img is not None and 1000 < img.shape[1] < 2500 and 400 < img.shape[0] < 1000
    assert 0.02 < _ink(img) < 0.6
    fig = topdown_figure(field, times, positions, positions.mean(1), area=area, title="three UAVs")
    ax = fig.axes[0]
    assert ax.get_title() == "three UAVs" and ax.get_xlabel() == "x [m]" and ax.get_ylabel() == "y [m]"
    assert ax.get_aspect() == 1.0 and ax.get_xlim() == (0.0, 100.0) and ax.get_ylim() == (-20.0, 20.0)
    assert len(_tick_labels(ax, "x")) >= 3 and len(_tick_labels(ax, "y")) >= 3
    (circles,) = [c for c in ax.collections if isinstance(c, PatchCollection)]
    assert len(circles.get_paths()) == 2
    assert [tuple(ln.get_color()) for ln in ax.get_lines()[1:]] == uav_colours(3)
    assert {"target path", "UAV 0", "UAV 2", "start", "end"} <= {t.get_text() for t in fig.legends[0].get_texts()}
    with pytest.raises(ValueError, match="positions must be"):
        topdown_figure(field, times[:-1], positions)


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


def test_a_network_controller_gives_the_same_episode_in_process_and_in_workers():
    """Torch's sums differ with its thread count (at about 1e-7 m here), so both paths fly on one thread; the
    caller's own setting comes back afterwards."""
    import torch

    cfg = dict(scenario="paper-low", controller="mappo", seeds=[8040, 3], num_uavs=6, dynamics="kinematic", max_steps=12)
    before = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        serial = evaluate(EvalConfig(**cfg, workers=1), progress=False)
        assert torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(before)
    parallel = evaluate(EvalConfig(**cfg, workers=2), progress=False)
    for a, b in zip(serial, parallel):
        assert a["metrics"] == b["metrics"]
        np.testing.assert_array_equal(a["trajectory"]["positions"], b["trajectory"]["positions"])
