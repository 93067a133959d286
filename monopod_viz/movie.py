"""Animation frames of a matplotlib figure that follows the body, written as GIF or video.

Shared by ``monopod animate`` for a run directory (:mod:`monopod_tools.animate`) and for a
bag (:mod:`monopod_viz.animate_bag`).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

VIEW_M = 1.6  # width of the window that follows the body [m]
GIF_COLORS = 64


def follow_frame(fig, ax, x_m: float, y_mid_m: float) -> np.ndarray:
    """Centre the view on the body at ``x_m`` (heights around ``y_mid_m``) and return the
    drawn figure as an RGB image."""
    ax.set_xlim(x_m - VIEW_M / 2, x_m + VIEW_M / 2)
    ax.set_ylim(y_mid_m - 0.45, y_mid_m + 0.2)
    fig.canvas.draw()
    return np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()


def write_movie(frames: list[np.ndarray], out: str | Path, fps: float) -> Path:
    """``frames`` as an animated GIF (Pillow) or, for any other suffix, a video (imageio)."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    if out.suffix == ".gif":
        from PIL import Image
        images = [Image.fromarray(f).quantize(colors=GIF_COLORS) for f in frames]
        images[0].save(out, save_all=True, append_images=images[1:],
                       duration=int(round(1000 / fps)), loop=0, optimize=True)
    else:
        import imageio.v2 as imageio
        imageio.mimwrite(out, frames, fps=fps)
    return out
