"""Video: MP4 (H.264) and GIF round trips, the streaming recorder, errors, and the example script."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gym_uav_formation.render import VideoRecorder, write_video

imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg")
iio = pytest.importorskip("imageio.v3")

ROOT = Path(__file__).resolve().parents[1]


def make_frames(n=10, h=48, w=64):
    """Distinct frames: a gradient background and a moving white square."""
    yy, xx = np.mgrid[0:h, 0:w]
    base = np.stack([xx * 255 // w, yy * 255 // h, np.full_like(xx, 90)], -1).astype(np.uint8)
    out = []
    for k in range(n):
        f = base.copy()
        x0 = 2 + 4 * k
        f[10:22, x0:x0 + 12] = 255
        out.append(f)
    return out


def read_mp4(path):
    gen = imageio_ffmpeg.read_frames(str(path))
    meta = next(gen)
    w, h = meta["size"]
    frames = [np.frombuffer(b, np.uint8).reshape(h, w, 3) for b in gen]
    return meta, frames


def test_mp4_roundtrip_h264(tmp_path):
    frames = make_frames(12)
    path = write_video(tmp_path / "a.mp4", frames, fps=12)
    meta, back = read_mp4(path)
    assert meta["codec"].startswith("h264")
    assert len(back) == len(frames)
    assert meta["size"] == (64, 48) and abs(meta["fps"] - 12) < 0.01
    err = np.mean([np.abs(a.astype(int) - b).mean() for a, b in zip(frames, back)])
    assert err < 6  # lossy, but the same pictures


def test_mp4_odd_size_is_padded_to_even(tmp_path):
    frames = make_frames(5, h=47, w=63)
    meta, back = read_mp4(write_video(tmp_path / "odd.mp4", frames, fps=10))
    assert meta["size"] == (64, 48) and len(back) == 5
    assert np.abs(back[2][:47, :63].astype(int) - frames[2]).mean() < 6


def test_gif_roundtrip(tmp_path):
    frames = make_frames(8)
    path = write_video(tmp_path / "a.gif", frames, fps=10)
    back = iio.imread(path, index=None)
    assert back.shape[0] == len(frames) and back.shape[1:3] == (48, 64)
    err = np.mean([np.abs(a.astype(int) - b[..., :3]).mean() for a, b in zip(frames, back)])
    assert err < 4  # one 256-colour palette for all frames
    assert iio.immeta(path)["duration"] == 100  # ms per frame
    assert iio.immeta(path).get("loop", 0) == 0


def test_recorder_streams_and_closes(tmp_path):
    frames = make_frames(6)
    with VideoRecorder(tmp_path / "sub" / "r.mp4", fps=6) as rec:
        for f in frames:
            rec.append(f)
        rec.append(np.concatenate([frames[0], np.full((48, 64, 1), 255, np.uint8)], -1))  # RGBA: alpha dropped
        assert rec.frame_count == 7
    assert rec.closed
    rec.close()  # idempotent
    assert len(read_mp4(tmp_path / "sub" / "r.mp4")[1]) == 7
    with pytest.raises(RuntimeError):
        rec.append(frames[0])


def test_recorder_closes_on_exception(tmp_path):
    frames = make_frames(4)
    for ext in (".mp4", ".gif"):
        path = tmp_path / f"boom{ext}"
        with pytest.raises(KeyError):
            with VideoRecorder(path, fps=5) as rec:
                rec.extend(frames[:3])
                raise KeyError("interrupted")
        n = len(read_mp4(path)[1]) if ext == ".mp4" else iio.imread(path, index=None).shape[0]
        assert n == 3


def test_errors(tmp_path):
    frames = make_frames(3)
    with pytest.raises(ValueError, match="extension"):
        write_video(tmp_path / "a.avi", frames)
    with pytest.raises(ValueError, match="no frames"):
        write_video(tmp_path / "a.mp4", [])
    with pytest.raises(ValueError, match="same size"):
        write_video(tmp_path / "a.mp4", [frames[0], make_frames(1, h=40)[0]])
    with pytest.raises(TypeError, match="uint8"):
        write_video(tmp_path / "a.gif", [f.astype(np.float32) / 255 for f in frames])
    with pytest.raises(ValueError, match="shape"):
        write_video(tmp_path / "a.gif", [np.zeros((48, 64), np.uint8)])
    with pytest.raises(ValueError, match="fps"):
        VideoRecorder(tmp_path / "a.mp4", fps=0)
    rec = VideoRecorder(tmp_path / "b.gif")
    rec.append(frames[0])
    with pytest.raises(ValueError, match="same size"):
        rec.append(make_frames(1, w=32)[0])
    rec.close()
    assert not list(tmp_path.glob("a.*"))  # nothing written for invalid calls


def test_missing_imageio_ffmpeg_says_how_to_install(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)  # makes `import imageio_ffmpeg` fail
    with pytest.raises(ImportError, match=r"pip install gym_uav_formation\[video\]"):
        write_video(tmp_path / "a.mp4", make_frames(2))


def test_record_video_example(tmp_path):
    res = subprocess.run([sys.executable, str(ROOT / "examples" / "record_video.py"), "--seconds", "0.5", "--fps", "8",
                          "--width", "96", "--height", "72", "--gif-scale", "0.5", "--out", str(tmp_path)],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    meta, back = read_mp4(tmp_path / "demo.mp4")
    assert meta["codec"].startswith("h264") and meta["size"] == (96, 72) and len(back) == 4
    assert iio.imread(tmp_path / "demo.gif", index=None).shape[:3] == (4, 36, 48)
    assert (tmp_path / "demo_topdown.png").exists()
    assert "ms a frame" in res.stdout
