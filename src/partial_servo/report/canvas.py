"""Figures without pyplot: each figure is a matplotlib ``Figure`` on its own Agg canvas.

No global figure state (pyplot's figure manager, its backend, ``plt.close``): a figure lives
while it is referenced, and nothing here chooses or needs a backend (a notebook shows a
returned figure as the value of its cell, or with ``display(fig)``). The ``matplotlib`` import
is the report's alone: the command line imports this module only when it draws.

:func:`save_png` writes with one draw: ``Figure.tight_layout`` leaves a placeholder layout
engine on the figure, and ``savefig`` makes a whole extra draw (text layout and ticks included)
for a figure that has an engine; the layout is done, so the placeholder is dropped first. And
zlib's fastest level (:data:`PNG_COMPRESS_LEVEL`).
"""

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.layout_engine import PlaceHolderLayoutEngine

# The pixel density of every PNG the package writes.
DPI = 110
# zlib's fastest level for the PNGs: the same pixels (PNG is lossless), files about 6 % larger,
# encoding several times faster (docs/PERFORMANCE.md).
PNG_COMPRESS_LEVEL = 1


def new_figure(figsize=None, **kwargs):
    """A ``Figure`` (``figsize`` in inches, other keywords as ``Figure``'s) on an Agg canvas."""
    figure = Figure(figsize=figsize, **kwargs)
    FigureCanvasAgg(figure)
    return figure


def subplots(nrows=1, ncols=1, *, figsize=None, **kwargs):
    """(figure, axes) as ``pyplot.subplots`` returns them (``sharex``, ``squeeze``, ... as
    ``Figure.subplots``), on a new :func:`new_figure`."""
    figure = new_figure(figsize=figsize)
    return figure, figure.subplots(nrows, ncols, **kwargs)


def save_png(figure, path, dpi=DPI):
    """Write ``figure`` as a PNG at ``path`` (one draw; see the module's note)."""
    if isinstance(figure.get_layout_engine(), PlaceHolderLayoutEngine):
        figure.set_layout_engine(None)
    figure.savefig(path, dpi=dpi, format="png", pil_kwargs={"compress_level": PNG_COMPRESS_LEVEL})
