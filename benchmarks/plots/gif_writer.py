"""GIF writing for `stsf animate`: frames by blitting, one fixed palette, no dithering.

`FuncAnimation.save` asks the canvas for a full redraw after every frame and `PillowWriter`
renders the whole figure again to grab it. With a thousand paths, tick labels and a legend that
never change, that is most of the cost. Here the static figure is rendered once; each frame
restores that background and draws only the moving artists on top.
"""

from __future__ import annotations

import numpy as np
from matplotlib.animation import PillowWriter
from matplotlib.backends.backend_agg import FigureCanvasAgg
from PIL import Image


class StillCanvas(FigureCanvasAgg):
    def draw_idle(self, *args, **kwargs) -> None:
        """FuncAnimation asks for a full redraw after every frame; the writer blits instead."""


class BlittingPillowWriter(PillowWriter):
    """PillowWriter that grabs a frame by drawing the moving artists over a cached background
    instead of re-rendering the whole figure (ticks, legend, a thousand paths) every frame."""

    def __init__(
        self, fps: float, background, moving: list, swatches: np.ndarray, backdrop="white"
    ) -> None:
        from matplotlib.colors import to_rgb

        super().__init__(fps=fps)
        self.background, self.moving = background, moving
        self.swatches = np.asarray(swatches, dtype=float).reshape(-1, 4)[:, :3]  # RGB frames need
        self.backdrop = np.array(to_rgb(backdrop))  # the colour drones are drawn over
        self.palette: Image.Image | None = None

    def grab_frame(self, **savefig_kwargs) -> None:
        canvas = self.fig.canvas
        canvas.restore_region(self.background)
        for artist in self.moving:
            artist.axes.draw_artist(artist)
        rgb = Image.frombuffer(
            "RGBA", canvas.get_width_height(), canvas.buffer_rgba(), "raw", "RGBA", 0, 1
        ).convert("RGB")
        if self.palette is None:
            self.palette = _palette(rgb, self.swatches, self.backdrop)
        # One fixed palette, no dithering: unchanged pixels stay identical between frames, so
        # the GIF stores only what moved (dithering noise would change every pixel).
        self._frames.append(rgb.quantize(palette=self.palette, dither=Image.Dither.NONE))


def _palette(
    first_frame: Image.Image, state_colours: np.ndarray, backdrop: np.ndarray | None = None
) -> Image.Image:
    """256 colours: the first frame's own (median cut) plus every state colour blended into the
    background (`backdrop`, white by default) and into the black disc edge, which later frames
    need once robots move, wait or park where frame 0 had none."""
    backdrop = np.ones(3) if backdrop is None else np.asarray(backdrop, dtype=float)
    swatches = []
    for colour in state_colours:
        for alpha in np.linspace(0.15, 1.0, 12):
            swatches.append(alpha * colour + (1 - alpha) * backdrop)
            swatches.append(alpha * colour)
    extra = np.round(255 * np.array(swatches)).astype(int).reshape(-1).tolist()
    own = 256 - len(swatches)
    base = first_frame.quantize(
        colors=own, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE
    )
    colours = base.getpalette()[: 3 * own]
    colours += [0] * (3 * own - len(colours))  # fewer distinct colours than asked for
    palette = Image.new("P", (1, 1))
    palette.putpalette(colours + extra)
    return palette
