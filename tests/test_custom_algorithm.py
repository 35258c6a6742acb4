"""examples/custom_algorithm.py: trains on a tiny budget, evaluates through the harness, and its
controller works from the CLI as ``examples.custom_algorithm:MyController``."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_custom_algorithm_trains_and_evaluates(tmp_path):
    out = tmp_path / "ca"
    res = subprocess.run([sys.executable, str(ROOT / "examples" / "custom_algorithm.py"), "--budget", "4", "--population", "2",
                          "--max-steps", "5", "--eval-seeds", "0", "--eval-max-steps", "4", "--workers", "1", "--out", str(out)],
                         capture_output=True, text=True, timeout=180, cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert "CEM iteration 2/2" in res.stdout and "| linear-cem | 1 |" in res.stdout
    saved = json.loads((out / "params.json").read_text())
    assert len(saved["params"]) == 7 and len(saved["history"]) == 2
    assert (out / "table.md").is_file() and (out / "table.csv").is_file()
    prov = json.loads((out / "table.provenance.json").read_text())
    assert prov["seeds"] == [0] and prov["config"][1]["controller"] == "examples.custom_algorithm:MyController"


def test_module_attr_spec_from_the_console_script_in_the_repo_root(tmp_path):
    exe = Path(sys.executable).with_name("uav-formation")
    if not exe.is_file():
        pytest.skip("console script not installed")
    res = subprocess.run([str(exe), "eval", "--controller", "examples.custom_algorithm:MyController", "--scenario", "paper-low",
                          "--num-uavs", "2", "--dynamics", "kinematic", "--sensing", "none", "--seeds", "0-1", "--max-steps",
                          "3", "--workers", "2", "--no-progress", "--out", str(tmp_path)],
                         capture_output=True, text=True, timeout=180, cwd=ROOT)
    assert res.returncode == 0, res.stderr
    assert "| examples.custom_algorithm:MyController | 2 |" in res.stdout
