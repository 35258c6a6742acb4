import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_fly_world_example_tracks():
    res = subprocess.run([sys.executable, str(ROOT / "examples" / "fly_world.py"), "--seconds", "4", "--num-uavs", "2"],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    rms_cm = float(res.stdout.split("tracking RMS")[1].split("cm")[0])
    assert rms_cm < 5.0
