"""``uav-formation`` harness subcommands end to end on tiny settings, and their bad-input handling."""

import csv
import json
import subprocess
import sys
from pathlib import Path

import cv2
import pytest

import gym_uav_formation
from gym_uav_formation.cli import main
from gym_uav_formation.harness.commands import parse_seeds

ROOT = Path(__file__).resolve().parents[1]
FAST = ["--seeds", "0", "--max-steps", "4", "--dynamics", "kinematic", "--sensing", "none", "--workers", "1", "--no-progress"]
HAVE_IAPF = (ROOT / "gym_uav_formation" / "baselines" / "iapf.py").is_file()


def rows(path: Path) -> list[dict]:
    return list(csv.DictReader(path.open()))


def test_parse_seeds():
    assert parse_seeds("0-3") == [0, 1, 2, 3] and parse_seeds("5") == [5] and parse_seeds("1,3,1") == [1, 3]
    assert parse_seeds("0-1,7") == [0, 1, 7]
    for bad in ("a", "3-1", "1-", "", "-2"):
        with pytest.raises(ValueError):
            parse_seeds(bad)


def test_eval_writes_table_provenance_plot_and_video(tmp_path, capsys):
    out = tmp_path / "eval"
    assert main(["eval", "--scenario", "paper-low", "--controller", "fly-at-target", "--num-uavs", "3", *FAST,
                 "--out", str(out), "--plot", str(tmp_path / "p.png"), "--video", str(tmp_path / "v.gif")]) == 0
    printed = capsys.readouterr().out
    assert "| fly-at-target | 1 |" in printed and "Tra. Err. (m)" in printed
    (line,) = rows(out / "eval.csv")
    assert line["scenario"] == "paper-low" and line["controller"] == "fly-at-target" and line["episodes"] == "1"
    prov = json.loads((out / "eval.provenance.json").read_text())
    assert prov["seeds"] == [0] and prov["gym_uav_formation_version"] == gym_uav_formation.__version__
    assert prov["config"]["max_steps"] == 4 and prov["config"]["env_kwargs"] == {"sensing": None}
    episodes = json.loads((out / "eval_episodes.json").read_text())
    assert episodes[0]["seed"] == 0 and "tracking_error_m" in episodes[0]["metrics"]
    assert (tmp_path / "p.png").stat().st_size > 0 and (tmp_path / "v.gif").stat().st_size > 0


def test_compare_writes_table_i_and_one_panel_per_method(tmp_path):
    controllers = ["fly-at-target", "random"] + (["iapf"] if HAVE_IAPF else [])
    out = tmp_path / "cmp"
    assert main(["compare", "--scenarios", "paper-low,paper-high", "--controllers", ",".join(controllers), "--num-uavs", "3",
                 *FAST, "--out", str(out)]) == 0
    lines = rows(out / "table_i.csv")
    assert [(ln["scenario"], ln["controller"]) for ln in lines] == [(s, c) for s in ("paper-low", "paper-high") for c in controllers]
    md = (out / "table_i.md").read_text()
    assert "## scenario: paper-low" in md and "## scenario: paper-high" in md
    prov = json.loads((out / "table_i.provenance.json").read_text())
    assert prov["seeds"] == [0] and len(prov["config"]) == 2 * len(controllers)
    for s in ("paper-low", "paper-high"):
        img = cv2.imread(str(out / f"trajectories_{s}.png"))
        assert img is not None and img.shape[0] > 250 * len(controllers)  # one stacked panel per method


def test_cross_scale_table_iii(tmp_path):
    out = tmp_path / "cs"
    assert main(["cross-scale", "--controller", "fly-at-target", "--train-n", "2", "--test-n", "3,4", *FAST, "--out", str(out)]) == 0
    assert [ln["N"] for ln in rows(out / "table_iii.csv")] == ["2 (train)", "3", "4"]
    assert (out / "cross_scale.png").is_file() and (out / "table_iii.provenance.json").is_file()


def test_formation_defs_bar_chart_and_table(tmp_path, capsys):
    out = tmp_path / "fd"
    assert main(["formation-defs", "--seeds", "0", "--max-steps", "3", "--dynamics", "kinematic", "--workers", "1",
                 "--no-progress", "--out", str(out)]) == 0
    lines = rows(out / "formation_defs.csv")
    assert [ln["definition"] for ln in lines] == ["position", "displacement", "distance", "graph"]
    assert float(lines[0]["total_path_length_m_mean"]) > 0
    assert (out / "formation_defs.png").is_file() and (out / "formation_defs.provenance.json").is_file()
    assert "| graph | 1 |" in capsys.readouterr().out


def test_render_and_list_controllers(tmp_path, capsys):
    gif = tmp_path / "ep.gif"
    assert main(["render", "--controller", "random", "--scenario", "paper-low", "--num-uavs", "2", "--max-steps", "3",
                 "--dynamics", "kinematic", "--sensing", "none", "--size", "96x64", "--out", str(gif)]) == 0
    assert gif.stat().st_size > 0
    import imageio.v2 as imageio

    assert imageio.mimread(gif)[0].shape[:2] == (64, 96)  # --size sets the frame size
    assert main(["list-controllers"]) == 0
    listing = capsys.readouterr().out
    assert "fly-at-target" in listing and "mappo" in listing and "module:attr" in listing


@pytest.mark.parametrize("argv, message", [
    (["eval", "--controller", "nope"], "unknown controller 'nope'"),
    (["eval", "--controller", "no_such_module_xyz:Ctrl"], "cannot import"),
    (["eval", "--scenario", "nowhere"], "unknown scenario 'nowhere'"),
    (["eval", "--seeds", "x-y"], "bad seeds 'x-y'"),
    (["eval", "--episodes", "5", "--seeds", "0-1"], "--episodes 5"),
    (["compare", "--scenarios", "paper-low", "--controllers", "random,nope"], "unknown controller 'nope'"),
    (["cross-scale", "--test-n", "4,x"], "bad --test-n"),
    (["render", "--out", "episode.avi"], ".mp4 or .gif"),
    (["render", "--size", "big"], "--size must be WIDTHxHEIGHT"),
    (["bench", "--only", "gpu"], "unknown benchmark"),
])
def test_bad_input_exits_2_with_a_message(argv, message, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_console_script_bad_input_has_no_traceback():
    exe = Path(sys.executable).with_name("uav-formation")
    if not exe.is_file():
        pytest.skip("console script not installed")
    res = subprocess.run([str(exe), "eval", "--controller", "nope"], capture_output=True, text=True, timeout=60)
    assert res.returncode == 2 and "unknown controller 'nope'" in res.stderr and "Traceback" not in res.stderr


def test_bench_quick_prints_json(capsys):
    assert main(["bench", "--quick", "--only", "sim"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["quick"] is True and report["results"]["sim"]["result"]["rtf"][0]["num_uavs"] == 6


def test_examples_evaluate_wrapper_still_runs():
    res = subprocess.run([sys.executable, str(ROOT / "examples" / "evaluate.py"), "--policy", "fly-at-target", "--scenario",
                          "paper-low", "--num-uavs", "2", "--dynamics", "kinematic", "--seeds", "0", "--max-steps", "3"],
                         capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert res.returncode == 0, res.stderr
    assert "| fly-at-target |" in res.stdout and "min_obstacle_distance_m" in res.stdout
