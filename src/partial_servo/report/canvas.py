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

import math

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.layout_engine import PlaceHolderLayoutEngine
from matplotlib.ticker import FuncFormatter, NullFormatter, NullLocator

# The pixel density of every PNG the package writes.
DPI = 110
# zlib's fastest level for the PNGs: the same pixels (PNG is lossless), files about 6 % larger,
# encoding several times faster (docs/PERFORMANCE.md).
PNG_COMPRESS_LEVEL = 1


def new_figure(figsize=None, **kwargs):
    """A ``Figure`` (``figsize`` in inches, other keywords as ``Figure``'s) on an Agg canvas."""
    figure = Figure(figsize=figsize, **{"dpi": DPI, **kwargs})
    FigureCanvasAgg(figure)
    return figure


def subplots(nrows=1, ncols=1, *, figsize=None, **kwargs):
    """(figure, axes) as ``pyplot.subplots`` returns them (``sharex``, ``squeeze``, ... as
    ``Figure.subplots``), on a new :func:`new_figure`."""
    figure = new_figure(figsize=figsize)
    return figure, figure.subplots(nrows, ncols, **kwargs)


_SUPERSCRIPTS = str.maketrans("-0123456789", "\u207b\u2070\u00b9\u00b2\u00b3\u2074\u2075\u2076\u2077\u2078\u2079")
# A log axis spanning more decades than this draws no minor ticks (their grid is clutter there).
MINOR_DECADES = 2.0


def _power_of_ten(value, position=None):
    """A log axis's tick label in plain text: 10 with a Unicode superscript at a decade
    (``10\u207b\u00b3``), else ``%g``."""
    if not value > 0.0:
        return ""
    exponent = round(math.log10(value))
    if abs(math.log10(value) - exponent) < 1e-9:
        return "10" + str(exponent).translate(_SUPERSCRIPTS)
    return f"{value:g}"


def plain_log_labels(ax):
    """Label the log-scaled axes of ``ax`` in plain text (:func:`_power_of_ten`), with no minor
    ticks where an axis spans more than :data:`MINOR_DECADES` decades; call it once the data
    are plotted. matplotlib's default labels are mathtext (``$10^{-3}$``), and its first math
    string costs a parse of the whole grammar (0.15-0.6 s here, more than drawing the figure);
    each minor tick is a few artists more."""
    for axis, scale, limits in ((ax.xaxis, ax.get_xscale(), ax.get_xlim), (ax.yaxis, ax.get_yscale(), ax.get_ylim)):
        if scale != "log":
            continue
        axis.set_major_formatter(FuncFormatter(_power_of_ten))
        low, high = sorted(limits())
        decades = math.log10(high / low) if low > 0.0 else math.inf
        if decades > MINOR_DECADES:
            axis.set_minor_locator(NullLocator())
        else:  # minor labels only where the axis may hold no decade
            axis.set_minor_formatter(FuncFormatter(_power_of_ten) if decades < 1.0 else NullFormatter())


def save_png(figure, path, dpi=DPI):
    """Write ``figure`` as a PNG at ``path`` (one draw; see the module's note)."""
    if isinstance(figure.get_layout_engine(), PlaceHolderLayoutEngine):
        figure.set_layout_engine(None)
    figure.savefig(path, dpi=dpi, format="png", pil_kwargs={"compress_level": PNG_COMPRESS_LEVEL})
