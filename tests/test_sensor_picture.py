import subprocess
import sys
from pathlib import Path

import cv2

ROOT = Path(__file__).resolve().parents[1]


def test_sensor_picture_example(tmp_path):
    out = tmp_path / "sensor.png"
    res = subprocess.run([sys.executable, str(ROOT / "examples" / "sensor_picture.py"), "--obstacles", "medium", "--out", str(out)],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    img = cv2.imread(str(out))
    assert img is not None and img.shape[0] >= 3 * 150 and img.shape[1] > 300 + 360
