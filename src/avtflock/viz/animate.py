"""A video of one run (MP4 through imageio-ffmpeg, GIF through Pillow).

What a frame shows and how it is drawn is :mod:`avtflock.viz.animation_frame` (the arena, a
view following the flock, GPS states, estimates, neighbour links, a clock, a timeline and the
events of the run); this module chooses the frames, renders them and writes the file.

Frames are the samples nearest to ``t0 + k · speed / fps`` (see :func:`frame_indices`): a
video of ``(t_end − t0) · fps / speed + 1`` frames played at ``fps`` runs ``speed`` times
faster than the simulation. Drawing uses blitting: the static part of the figure is rendered
once and every frame only restores it and draws the moving artists, then hands the RGBA
buffer straight to the encoder (no figure redraw, no intermediate image files).

References
----------
Seed paper §5 (the experiment the default ``paper`` scenario reproduces).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from avtflock.errors import InputError
from avtflock.io.staging import atomic_path
from avtflock.sim.results import SimulationResult
from avtflock.viz.animation_frame import KEY_COLORS, STATE_COLORS, Scene

FORMATS: tuple[str, ...] = ("mp4", "gif")
DEFAULT_FPS = 20.0
DEFAULT_SPEED = 20.0
MAX_FPS = 120.0
DPI = {"mp4": 100.0, "gif": 62.5}
"""Default resolution per format, dots per inch of the
:data:`~avtflock.viz.animation_frame.FIG_SIZE` frame: 1280 × 720 (MP4), 800 × 450 (GIF)."""


class AnimationError(InputError):
    """Invalid animation options (frame rate, speed, format)."""


@dataclass(frozen=True)
class AnimationInfo:
    """What :func:`animate` wrote: the file, its format, frames, frame rate and timings."""

    path: Path
    format: str
    n_frames: int
    fps: float
    speed: float
    size: tuple[int, int]
    wall_time_s: float

    @property
    def duration_s(self) -> float:
        """Length of the video, s."""
        return self.n_frames / self.fps


# --- frames and formats -------------------------------------------------------------------


def check_options(fps: float, speed: float, fmt: str | None = None) -> None:
    """Raise :class:`AnimationError` (one line) for a bad frame rate, speed or format."""
    if not (isinstance(fps, int | float) and math.isfinite(fps) and 0 < fps <= MAX_FPS):
        raise AnimationError(f"--fps {fps}: must be a number in (0, {MAX_FPS:g}]")
    if not (isinstance(speed, int | float) and math.isfinite(speed) and speed > 0):
        raise AnimationError(f"--speed {speed}: must be a positive number (20 = 20× real time)")
    if fmt is not None and fmt not in FORMATS:
        raise AnimationError(f"--format {fmt!r}: must be one of {', '.join(FORMATS)}")


def frame_times(t: NDArray[np.float64], fps: float, speed: float) -> NDArray[np.float64]:
    """Simulation times of the frames, s: ``t0 + k · speed / fps``.

    For k = 0 … ⌊(t_end − t0) · fps / speed⌋, so a run of D seconds gives
    ⌊D · fps / speed⌋ + 1 frames (the first sample is always shown).
    """
    check_options(fps, speed)
    if t.size == 0:
        return np.zeros(0)
    span = float(t[-1] - t[0])
    n = int(math.floor(span * fps / speed + 1e-9)) + 1
    return float(t[0]) + np.arange(n) * (speed / fps)


def frame_indices(t: NDArray[np.float64], fps: float, speed: float) -> NDArray[np.intp]:
    """Index of the recorded sample nearest to each frame time (see :func:`frame_times`)."""
    tf = frame_times(t, fps, speed)
    if tf.size == 0:
        return np.zeros(0, dtype=np.intp)
    hi = np.clip(np.searchsorted(t, tf), 1, max(1, t.size - 1))
    lo = hi - 1
    if t.size == 1:
        return np.zeros(tf.size, dtype=np.intp)
    return np.where(np.abs(t[hi] - tf) < np.abs(tf - t[lo]), hi, lo).astype(np.intp)


def video_format(path: Path | None, fmt: str | None) -> str:
    """The format of a video: ``fmt`` if given (checked against the suffix), else the suffix
    of ``path``, else ``"mp4"``; raises :class:`AnimationError` (one line) on a conflict."""
    suffix = path.suffix.lower().lstrip(".") if path is not None else ""
    if fmt is None:
        if not suffix:
            return "mp4"
        if suffix not in FORMATS:
            raise AnimationError(
                f"{path}: unknown video format {suffix!r} (use .mp4 or .gif, or --format)"
            )
        return suffix
    if fmt not in FORMATS:
        raise AnimationError(f"--format {fmt!r}: must be one of {', '.join(FORMATS)}")
    if suffix and suffix != fmt:
        raise AnimationError(f"{path}: file name ends in .{suffix} but --format is {fmt}")
    return fmt


# --- writing -------------------------------------------------------------------------------


def _check_run(result: SimulationResult) -> None:
    if result.t.size == 0:
        raise AnimationError("the run has no samples to animate")


def animate(
    result: SimulationResult,
    path: str | Path,
    *,
    fps: float = DEFAULT_FPS,
    speed: float = DEFAULT_SPEED,
    fmt: str | None = None,
    dpi: float | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> AnimationInfo:
    """Write a video of a run.

    Parameters
    ----------
    result : SimulationResult
    path : str or Path
        Output file (``.mp4`` or ``.gif``); written via a temporary file and renamed.
    fps : float
        Frames per second of the video, in (0, 120].
    speed : float
        Simulated seconds per second of video (20: the 950 s paper run is a ~48 s video).
    fmt : {"mp4", "gif"}, optional
        Default: from the file name's suffix, else ``"mp4"``.
    dpi : float, optional
        Resolution of the 12.8 × 7.2 in frame; default 100 (1280 × 720) for MP4 and 62.5
        (800 × 450) for GIF.
    progress : callable(step, total), optional
        Called after every frame.

    Returns
    -------
    AnimationInfo
        ``n_frames = ⌊(t_end − t0) · fps / speed⌋ + 1`` (see :func:`frame_indices`).

    Raises
    ------
    AnimationError
        Bad ``fps``, ``speed`` or format (one line).

    Notes
    -----
    Pillow merges a GIF frame identical to the previous one into it (longer duration); with
    the clock on every frame this only happens when ``speed / fps`` is below 0.05 s.
    """
    import time

    out = Path(path)
    kind = video_format(out, fmt)
    check_options(fps, speed, kind)
    _check_run(result)
    frames = frame_indices(result.t, fps, speed)
    start = time.perf_counter()
    scene = Scene(result, frames, fps, DPI[kind] if dpi is None else float(dpi))
    out.parent.mkdir(parents=True, exist_ok=True)
    try:
        with atomic_path(out, suffix=f".{kind}") as tmp:  # the writers go by the extension
            if kind == "mp4":
                _write_mp4(scene, tmp, fps, progress)
            else:
                _write_gif(scene, tmp, fps, progress)
    finally:
        scene.close()
    return AnimationInfo(
        out,
        kind,
        int(frames.size),
        float(fps),
        float(speed),
        scene.size,
        time.perf_counter() - start,
    )


def _write_mp4(
    scene: Scene, path: Path, fps: float, progress: Callable[[int, int], None] | None
) -> None:
    import imageio_ffmpeg

    n = scene.frames.size
    writer = imageio_ffmpeg.write_frames(
        str(path),
        scene.size,
        pix_fmt_in="rgba",
        fps=float(fps),
        codec="libx264",
        quality=7,
        macro_block_size=1,
        ffmpeg_log_level="error",
        output_params=["-preset", "veryfast", "-movflags", "+faststart"],
    )
    writer.send(None)
    try:
        for f in range(n):
            writer.send(scene.draw(f))
            if progress is not None:
                progress(f + 1, n)
    finally:
        writer.close()


def _write_gif(
    scene: Scene, path: Path, fps: float, progress: Callable[[int, int], None] | None
) -> None:
    from PIL import Image, ImageColor

    n = scene.frames.size
    w, h = scene.size

    def rgb(f: int) -> Image.Image:
        img = Image.frombuffer("RGBA", (w, h), bytes(scene.draw(f)), "raw", "RGBA", 0, 1)
        return img.convert("RGB")

    # One palette for the whole GIF (no flicker between frames), from the first, middle and
    # last frames side by side: the legend holds every state colour, the last frame the
    # progress bar and the event texts.
    samples = [rgb(f) for f in sorted({0, n // 2, n - 1})]
    strip = Image.new("RGB", (w * len(samples), h + 64), "white")
    for k, img in enumerate(samples):
        strip.paste(img, (k * w, 0))
    # Swatches of the key colours, so that small markers keep their exact colour.
    for k, color in enumerate((*STATE_COLORS, *KEY_COLORS)):
        strip.paste(ImageColor.getrgb(color), (k * 100, h, k * 100 + 100, h + 64))
    palette = strip.quantize(colors=128, method=Image.Quantize.MEDIANCUT)
    images = []
    for f in range(n):
        images.append(rgb(f).quantize(palette=palette, dither=Image.Dither.NONE))
        if progress is not None:
            progress(f + 1, n)
    duration = max(10, int(round(1000.0 / fps / 10.0)) * 10)  # GIF delays are centiseconds
    images[0].save(
        path,
        format="GIF",
        save_all=True,
        append_images=images[1:],
        duration=duration,
        loop=0,
        optimize=False,
        disposal=1,
    )


def save_frame(
    result: SimulationResult,
    path: str | Path,
    t: float | None = None,
    *,
    fps: float = DEFAULT_FPS,
    speed: float = DEFAULT_SPEED,
    dpi: float = DPI["mp4"],
) -> Path:
    """Write the video frame nearest to time ``t`` (default: the last frame) as a PNG.

    The frame is what :func:`animate` with the same ``fps`` and ``speed`` shows then (the
    banner timing and the zoom smoothing depend on them).
    """
    from PIL import Image

    check_options(fps, speed)
    _check_run(result)
    frames = frame_indices(result.t, fps, speed)
    scene = Scene(result, frames, fps, dpi)
    try:
        tf = result.t[frames]
        f = frames.size - 1 if t is None else int(np.argmin(np.abs(tf - t)))
        w, h = scene.size
        img = Image.frombuffer("RGBA", (w, h), bytes(scene.draw(f)), "raw", "RGBA", 0, 1)
        out = Path(path)
        out.parent.mkdir(parents=True, exist_ok=True)
        img.convert("RGB").save(out, format="PNG")
        return out
    finally:
        scene.close()
