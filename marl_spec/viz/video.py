"""Writing frames: a GIF (Pillow), an MP4 (ffmpeg) or a PNG contact sheet."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..errors import DependencyNotInstalled
from .frames import Frame

__all__ = ["write_frames"]


def _strip(frames: Sequence[Frame], columns: int) -> Frame:
    """A contact sheet: frames left to right, ``columns`` per row, white gaps."""
    h, w = frames[0].shape[:2]
    gap = 6
    columns = max(1, min(columns, len(frames)))
    rows = (len(frames) + columns - 1) // columns
    sheet = np.full((rows * h + (rows - 1) * gap, columns * w + (columns - 1) * gap, 3), 255, dtype=np.uint8)
    for k, image in enumerate(frames):
        r, c = divmod(k, columns)
        sheet[r * (h + gap) : r * (h + gap) + h, c * (w + gap) : c * (w + gap) + w] = image[:, :, :3]
    return sheet


VIDEO_MISSING = 'MP4 output needs ffmpeg: pip install "marl-spec[video]" (or write .gif or .png)'
PILLOW_MISSING = 'GIF and PNG output need Pillow: pip install "marl-spec[viz]"'


def check_writer(out: str | os.PathLike[str]) -> None:
    """Raise now, before any frame is drawn, if ``write_frames`` could not write ``out``.

    Raises:
        ValueError: an unknown suffix.
        DependencyNotInstalled: Pillow (GIF, PNG) or ffmpeg support (MP4, the ``video`` extra) is missing.
    """
    import importlib.util
    import shutil

    suffix = Path(out).suffix.lower()
    if suffix not in (".gif", ".png", ".mp4"):
        raise ValueError(f"unknown output format {Path(out).suffix!r}; use .gif, .mp4 or .png")
    if suffix == ".mp4":
        if importlib.util.find_spec("imageio_ffmpeg") is None and shutil.which("ffmpeg") is None:
            raise DependencyNotInstalled(VIDEO_MISSING)
    elif importlib.util.find_spec("PIL") is None:
        raise DependencyNotInstalled(PILLOW_MISSING)


def write_frames(frames: Sequence[Frame], out: str | os.PathLike[str], *, fps: float = 2.0,
                 select: Sequence[int] | None = None, columns: int = 7) -> Path:
    """Write frames as ``.gif`` (Pillow), ``.mp4`` (imageio or ffmpeg) or ``.png`` (a strip).

    Args:
        frames: RGB frames of equal shape.
        out: the file; its suffix picks the format.
        fps: frames per second of an animation.
        select: only these frame indices (default: all).
        columns: frames per row of a PNG strip.

    Raises:
        ValueError: an unknown suffix or no frames.
        DependencyNotInstalled: MP4 without imageio-ffmpeg or ffmpeg (``check_writer``).
    """
    check_writer(out)
    path = Path(out)
    chosen = [frames[k] for k in select] if select is not None else list(frames)
    if not chosen:
        raise ValueError("no frames to write")
    suffix = path.suffix.lower()
    path.parent.mkdir(parents=True, exist_ok=True)
    if suffix == ".gif":
        from PIL import Image

        images = [Image.fromarray(np.asarray(f[:, :, :3], dtype=np.uint8)) for f in chosen]
        images[0].save(path, save_all=True, append_images=images[1:], duration=round(1000 / fps), loop=0)
    elif suffix == ".png":
        from PIL import Image

        Image.fromarray(_strip(chosen, columns)).save(path)
    elif suffix == ".mp4":
        _write_mp4(chosen, path, fps)
    else:
        raise ValueError(f"unknown output format {path.suffix!r}; use .gif, .mp4 or .png")
    return path


def _write_mp4(frames: Sequence[Frame], path: Path, fps: float) -> None:
    try:
        import imageio.v2 as imageio  # type: ignore[import-not-found,import-untyped,unused-ignore]
        import imageio_ffmpeg  # type: ignore[import-not-found,import-untyped,unused-ignore]  # noqa: F401

        with imageio.get_writer(path, fps=fps, macro_block_size=1) as writer:
            for f in frames:
                writer.append_data(f)
        return
    except ImportError:
        pass
    import shutil

    if shutil.which("ffmpeg") is None:
        raise DependencyNotInstalled(VIDEO_MISSING)
    import subprocess

    h, w = frames[0].shape[:2]
    cmd = ["ffmpeg", "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24", "-s", f"{w}x{h}",
           "-r", str(fps), "-i", "-", "-pix_fmt", "yuv420p", "-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2", str(path)]
    data = b"".join(np.ascontiguousarray(f[:, :, :3]).tobytes() for f in frames)
    subprocess.run(cmd, input=data, check=True)
