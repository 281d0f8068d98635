"""Video of a walk from the tracking camera: headless rendering (MUJOCO_GL=egl), GIF through
Pillow, MP4 through imageio-ffmpeg; the file appears atomically when the walk ends."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ...errors import ConfigError
from ...outputs import atomic_file
from . import constants as c

VIDEO_SUFFIXES = (".gif", ".mp4")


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


class VideoRecorder:
    """Captures frames at `fps` of simulated time while a walk runs; writes them on exit."""

    def __init__(self, model, data, path: Path, *, fps: float, size: tuple[int, int]) -> None:
        check_video_path(path)
        os.environ.setdefault("MUJOCO_GL", "egl")
        import mujoco

        self.mujoco = mujoco
        self.model, self.data, self.path = model, data, Path(path)
        self.period_s = 1.0 / fps
        self.fps = fps
        self.width, self.height = size
        self.next_time_s = 0.0
        self.frames: list[np.ndarray] = []
        self.renderer = None
        self.camera = model.camera(c.TRACKING_CAMERA).id

    def __enter__(self) -> "VideoRecorder":
        try:
            self.renderer = self.mujoco.Renderer(self.model, height=self.height, width=self.width)
        except Exception as exc:  # the GL back end is a property of the machine, not of the input
            raise ConfigError(f"cannot render video here (MUJOCO_GL={os.environ.get('MUJOCO_GL')}): {exc}") from None
        self.maybe_capture(self.data.time)
        return self

    def maybe_capture(self, time_s: float) -> None:
        """Render a frame if one is due at simulated time `time_s`."""
        if time_s + 1e-9 < self.next_time_s:
            return
        self.renderer.update_scene(self.data, camera=self.camera)
        self.frames.append(self.renderer.render().copy())
        self.next_time_s += self.period_s

    def __exit__(self, exc_type, exc, tb) -> None:
        if self.renderer is not None:
            self.renderer.close()
        if exc_type is not None or not self.frames:
            return
        with atomic_file(self.path) as tmp:
            if self.path.suffix.lower() == ".gif":
                from PIL import Image

                images = [Image.fromarray(f) for f in self.frames]
                images[0].save(tmp, format="GIF", save_all=True, append_images=images[1:],
                               duration=int(round(1000.0 / self.fps)), loop=0)
            else:
                import imageio_ffmpeg

                writer = imageio_ffmpeg.write_frames(str(tmp), (self.width, self.height), fps=self.fps,
                                                     macro_block_size=1, output_params=["-f", "mp4"])
                writer.send(None)
                for frame in self.frames:
                    writer.send(np.ascontiguousarray(frame))
                writer.close()
