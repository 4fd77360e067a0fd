"""Episode videos: RGB frames written as an MP4 or a GIF, atomically."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lanesim.core.atomic import atomic_path


def write_video(frames: list[np.ndarray], path: Path, fps: float) -> Path:
    """Write RGB frames as an MP4 (H.264 via imageio-ffmpeg), or a GIF if asked."""
    import imageio.v2 as imageio

    with atomic_path(path) as tmp:
        if path.suffix.lower() == ".gif":
            imageio.mimsave(tmp, frames, duration=1.0 / fps, loop=0)
        else:
            with imageio.get_writer(tmp, fps=fps, codec="libx264", quality=7,
                                    macro_block_size=16, format="FFMPEG") as writer:
                for frame in frames:
                    writer.append_data(frame)
    return path
