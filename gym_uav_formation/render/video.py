"""Write RGB frames to MP4 (H.264) or GIF.

* ``.mp4``: H.264 (libx264), yuv420p, ``+faststart``, through the ffmpeg binary that ships inside
  the ``imageio-ffmpeg`` wheel (OpenCV's wheels cannot encode H.264). Frames stream into the
  ffmpeg process as they come, so memory stays flat however long the video. yuv420p needs even
  dimensions: odd frames are padded by one row/column that repeats the edge.
* ``.gif``: Pillow (installed with ``imageio``). One global 256-colour palette is taken from the
  first frame and every later frame is mapped onto it without dithering: no palette flicker,
  deterministic output, and small files, because Pillow stores only the changed rectangle of
  each frame. The GIF is written on :meth:`VideoRecorder.close`; until then frames are kept as
  8-bit palette images (1 byte a pixel). GIF delays are whole centiseconds, so ``fps`` is
  rounded (24 fps plays at 25); Pillow merges consecutive identical frames into one longer frame.

Both need the ``video`` extra: ``pip install gym_uav_formation[video]``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterable, Optional

import numpy as np

FORMATS = (".mp4", ".gif")
_HINT = "pip install gym_uav_formation[video]"


def _import_imageio_ffmpeg():
    try:
        import imageio_ffmpeg
    except ImportError as e:
        raise ImportError(f"writing MP4 needs imageio-ffmpeg (it ships an ffmpeg binary): {_HINT}") from e
    return imageio_ffmpeg


def _import_pil():
    try:
        from PIL import Image
    except ImportError as e:
        raise ImportError(f"writing GIF needs Pillow (installed with imageio): {_HINT}") from e
    return Image


def _format(path: Path) -> str:
    ext = path.suffix.lower()
    if ext not in FORMATS:
        raise ValueError(f"unsupported video extension {path.suffix!r} for {str(path)!r}; use one of {', '.join(FORMATS)}")
    return ext


def check_frame(frame, index: int = 0, size: Optional[tuple[int, int]] = None) -> np.ndarray:
    """Validate one frame: uint8 (H, W, 3) RGB (an alpha channel is dropped); same (H, W) as ``size``."""
    a = np.asarray(frame)
    if a.dtype != np.uint8:
        raise TypeError(f"frame {index} has dtype {a.dtype}; frames must be uint8 RGB (H, W, 3), "
                        "e.g. np.clip(x * 255, 0, 255).astype(np.uint8)")
    if a.ndim != 3 or a.shape[2] not in (3, 4) or a.shape[0] < 1 or a.shape[1] < 1:
        raise ValueError(f"frame {index} has shape {a.shape}; frames must be (H, W, 3) RGB")
    if a.shape[2] == 4:
        a = a[..., :3]
    if size is not None and a.shape[:2] != tuple(size):
        raise ValueError(f"frame {index} is {a.shape[1]}x{a.shape[0]} (WxH) but the video is {size[1]}x{size[0]}: "
                         "all frames must have the same size")
    return np.ascontiguousarray(a)


def _pad_even(a: np.ndarray) -> np.ndarray:
    h, w = a.shape[:2]
    if h % 2 == 0 and w % 2 == 0:
        return a
    return np.pad(a, ((0, h % 2), (0, w % 2), (0, 0)), mode="edge")


class VideoRecorder:
    """Append frames one at a time to an ``.mp4`` or ``.gif`` file; use it as a context manager.

    Args:
        path: output file; the extension picks the format. Parent folders are created.
        fps: frames per second (> 0).
        crf: x264 constant rate factor for MP4 (0 lossless .. 51; 20 looks clean for renders).
        preset: x264 speed/size preset for MP4.
        loop: GIF loop count (0 = forever).

    ``append`` validates every frame (uint8, (H, W, 3), same size as the first). ``close`` is safe
    to call more than once (a recorder closed with no frames writes no file); leaving the ``with`` block through an exception still closes the
    file, keeping the frames appended so far.
    """

    def __init__(self, path, fps: float = 24.0, *, crf: int = 20, preset: str = "medium", loop: int = 0) -> None:
        self.path = Path(path)
        self.format = _format(self.path)
        if not (isinstance(fps, (int, float, np.number)) and not isinstance(fps, bool) and np.isfinite(fps) and fps > 0):
            raise ValueError(f"fps must be a positive number, got {fps!r}")
        self.fps, self.crf, self.preset, self.loop = float(fps), int(crf), preset, int(loop)
        if self.format == ".mp4":
            self._iio = _import_imageio_ffmpeg()
        else:
            self._image = _import_pil()
        self.size: Optional[tuple[int, int]] = None  # (H, W)
        self.frame_count = 0
        self.closed = False
        self._writer = None
        self._gif_frames: list = []
        self._palette = None

    # ------------------------------------------------------------------ writing
    def append(self, frame) -> None:
        if self.closed:
            raise RuntimeError(f"VideoRecorder for {self.path} is closed")
        a = check_frame(frame, self.frame_count, self.size)
        if self.size is None:
            self.size = a.shape[:2]
            self.path.parent.mkdir(parents=True, exist_ok=True)
        if self.format == ".mp4":
            self._append_mp4(a)
        else:
            self._append_gif(a)
        self.frame_count += 1

    def extend(self, frames: Iterable) -> None:
        for f in frames:
            self.append(f)

    def _append_mp4(self, a: np.ndarray) -> None:
        a = _pad_even(a)
        if self._writer is None:
            h, w = a.shape[:2]
            self._writer = self._iio.write_frames(
                str(self.path), (w, h), pix_fmt_in="rgb24", pix_fmt_out="yuv420p", fps=self.fps, codec="libx264",
                quality=None, macro_block_size=1, ffmpeg_log_level="error",
                output_params=["-crf", str(self.crf), "-preset", self.preset, "-movflags", "+faststart"])
            self._writer.send(None)  # start ffmpeg
        self._writer.send(a)

    def _append_gif(self, a: np.ndarray) -> None:
        Image = self._image
        im = Image.fromarray(a)  # uint8 (H, W, 3) is RGB
        if self._palette is None:
            self._palette = im.quantize(colors=256, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
            self._gif_frames.append(self._palette)
        else:
            self._gif_frames.append(im.quantize(palette=self._palette, dither=Image.Dither.NONE))

    # ------------------------------------------------------------------ closing
    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        try:
            if self.format == ".mp4" and self._writer is not None:
                self._writer.close()
            elif self.format == ".gif" and self._gif_frames:
                first, rest = self._gif_frames[0], self._gif_frames[1:]
                first.save(self.path, save_all=True, append_images=rest, duration=1000.0 / self.fps,
                           loop=self.loop, disposal=1)
        finally:
            self._writer, self._gif_frames = None, []

    def __enter__(self) -> "VideoRecorder":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:
            pass


def write_video(path, frames: Iterable, fps: float = 24.0, **kwargs) -> Path:
    """Write ``frames`` (uint8 RGB (H, W, 3), all the same size) to ``path`` (.mp4 or .gif); return the path.

    ``kwargs`` go to :class:`VideoRecorder` (``crf``, ``preset``, ``loop``). Raises ``ValueError``
    for an unknown extension, no frames, or frames of different sizes or shapes, ``TypeError``
    for a dtype other than uint8, and ``ImportError`` when the ``video`` extra is missing.
    Nothing is written when the arguments are invalid up front (extension, empty list).
    """
    path = Path(path)
    _format(path)
    if isinstance(frames, np.ndarray) and frames.ndim == 4:
        frames = list(frames)
    frames = list(frames)
    if not frames:
        raise ValueError(f"no frames to write to {str(path)!r}")
    first = check_frame(frames[0], 0)
    for i, f in enumerate(frames[1:], start=1):
        check_frame(f, i, first.shape[:2])
    with VideoRecorder(path, fps, **kwargs) as rec:
        rec.extend(frames)
    return path
