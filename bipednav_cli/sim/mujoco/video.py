"""Video of a walk from the tracking camera: headless rendering (MUJOCO_GL=egl), GIF through
Pillow, MP4 through imageio-ffmpeg; the file appears atomically when the writer is closed."""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

import numpy as np

from ...errors import ConfigError
from ...outputs import atomic_file
from . import constants as c

VIDEO_SUFFIXES = (".gif", ".mp4")
_NO_PREVENT_SIGINT = "IMAGEIO_FFMPEG_NO_PREVENT_SIGINT"


@contextlib.contextmanager
def _no_python_in_forked_child():
    """Start ffmpeg without imageio-ffmpeg's `preexec_fn` (its own switch for this): that hook
    runs Python in the forked child, and with JAX's threads running a fork that runs Python can
    deadlock (JAX warns so). ffmpeg then shares the process group, so a Ctrl-C stops it too;
    the video's temporary file is removed as for any unfinished video."""
    before = os.environ.get(_NO_PREVENT_SIGINT)
    os.environ[_NO_PREVENT_SIGINT] = "1"
    try:
        yield
    finally:
        if before is None:
            os.environ.pop(_NO_PREVENT_SIGINT, None)
        else:
            os.environ[_NO_PREVENT_SIGINT] = before


def check_video_path(path: Path) -> None:
    """Raise ConfigError unless `path` has a supported suffix (and, for .mp4, imageio-ffmpeg)."""
    suffix = Path(path).suffix.lower()
    if suffix not in VIDEO_SUFFIXES:
        raise ConfigError(f"unsupported video format {suffix or '(none)'!r} for {path}; use one of {', '.join(VIDEO_SUFFIXES)}")
    if suffix == ".mp4":
        try:
            import imageio_ffmpeg  # noqa: F401
        except ImportError:
            raise ConfigError("an .mp4 video needs the imageio-ffmpeg package; use .gif or install it") from None


class VideoWriter:
    """One video file fed frame by frame, across any number of walks; `close` publishes it.

    MP4 frames stream to a temporary file through ffmpeg (constant memory); GIF frames are kept
    until `close` (Pillow writes a GIF in one go). `close` renames the file into place, so a
    video that is never closed leaves nothing behind."""

    def __init__(self, path: Path, *, fps: float, size: tuple[int, int]) -> None:
        check_video_path(path)
        self.path, self.fps = Path(path), fps
        self.width, self.height = size
        self.frames: list[np.ndarray] = []
        self.count = 0
        self._tmp: Path | None = None
        self._ffmpeg = None

    def add(self, frame: np.ndarray) -> None:
        """Append one (height, width, 3) uint8 frame."""
        self.count += 1
        if self.path.suffix.lower() == ".gif":
            self.frames.append(frame)
            return
        if self._ffmpeg is None:
            import tempfile

            import imageio_ffmpeg

            fd, name = tempfile.mkstemp(prefix=f".{self.path.name}.partial-", suffix=".mp4",
                                        dir=self.path.parent if self.path.parent.exists() else None)
            os.close(fd)
            self._tmp = Path(name)
            self._ffmpeg = imageio_ffmpeg.write_frames(str(self._tmp), (self.width, self.height), fps=self.fps,
                                                       macro_block_size=1, output_params=["-f", "mp4"])
            with _no_python_in_forked_child():
                self._ffmpeg.send(None)  # starts ffmpeg
        self._ffmpeg.send(np.ascontiguousarray(frame))

    def close(self) -> Path | None:
        """Write (GIF) or finish (MP4) the file and move it into place; None if no frame came."""
        if self.count == 0:
            return None
        with atomic_file(self.path) as tmp:
            if self.path.suffix.lower() == ".gif":
                from PIL import Image

                images = [Image.fromarray(f) for f in self.frames]
                images[0].save(tmp, format="GIF", save_all=True, append_images=images[1:],
                               duration=int(round(1000.0 / self.fps)), loop=0)
            else:
                self._ffmpeg.close()
                os.replace(self._tmp, tmp)
        self.frames, self._ffmpeg, self._tmp = [], None, None
        return self.path

    def discard(self) -> None:
        """Drop the frames and any temporary file."""
        if self._ffmpeg is not None:
            self._ffmpeg.close()
        if self._tmp is not None and self._tmp.exists():
            self._tmp.unlink()
        self.frames, self._ffmpeg, self._tmp, self.count = [], None, None, 0


class VideoRecorder:
    """Renders frames of a walk at `fps` of simulated time from the tracking camera into a
    `VideoWriter`."""

    def __init__(self, model, data, writer: VideoWriter) -> None:
        os.environ.setdefault("MUJOCO_GL", "egl")
        import mujoco

        self.mujoco = mujoco
        self.model, self.data, self.writer = model, data, writer
        self.period_s = 1.0 / writer.fps
        self.next_time_s = 0.0
        self.renderer = None
        self.camera = model.camera(c.TRACKING_CAMERA).id

    def __enter__(self) -> "VideoRecorder":
        try:
            self.renderer = self.mujoco.Renderer(self.model, height=self.writer.height, width=self.writer.width)
        except Exception as exc:  # the GL back end is a property of the machine, not of the input
            raise ConfigError(f"cannot render video here (MUJOCO_GL={os.environ.get('MUJOCO_GL')}): {exc}") from None
        self.maybe_capture(self.data.time)
        return self

    def maybe_capture(self, time_s: float) -> None:
        """Render a frame if one is due at simulated time `time_s`."""
        if time_s + 1e-9 < self.next_time_s:
            return
        self.renderer.update_scene(self.data, camera=self.camera)
        self.writer.add(self.renderer.render().copy())
        self.next_time_s += self.period_s

    def __exit__(self, exc_type, exc, tb) -> None:
        if self.renderer is not None:
            self.renderer.close()
        if exc_type is not None:
            # A walk that raised publishes nothing: drop its frames and any partial MP4.
            self.writer.discard()
