import cv2
import numpy as np

from gym_uav_formation.cli import main
from gym_uav_formation.demo import DemoConfig, run_demo


def test_demo_flies_and_writes_png(tmp_path, capsys):
    m = run_demo(DemoConfig(duration=12.0, out=str(tmp_path)))
    line = capsys.readouterr().out
    assert "real time" in line and "contact UAV-steps" in line
    img = cv2.imread(str(tmp_path / "demo_trajectories.png"))
    assert img is not None and img.shape[2] == 3 and img.shape[1] > 1000
    # the paths really are coloured (viridis), not only grey obstacles on white
    assert np.any((img[..., 1].astype(int) - img[..., 2].astype(int)) > 60)
    assert m["sim_seconds"] == 12.0
    assert m["centroid_error_rms_m"] < 0.5  # the formation follows the target
    assert m["contact_uav_steps"]["obstacle"] == 0


def test_cli_demo(tmp_path):
    assert main(["demo", "--no-policy", "--duration", "2", "--obstacles", "low", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "demo_trajectories.png").is_file()
