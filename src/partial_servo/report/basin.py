"""The basin map's outputs: ``basin.png`` (looks to converge over the grid, the starts that did
not converge and those round-off decides marked, the diagram's sample), ``basin.csv`` (one row
per start) and ``basin.json`` (:meth:`partial_servo.analysis.basin.Basin.summary`)."""

import json
import logging
import os

import numpy as np

from partial_servo.files.output_folders import staged_folder
from partial_servo.report.canvas import new_figure, save_png

_logger = logging.getLogger(__name__)

_UNITS = {"X": "m", "Y": "m", "Z": "m", "dalpha": "slope", "dbeta": "slope"}


def _label(name):
    unit = _UNITS.get(name)
    return f"P0 {name} [{unit}]" if unit else f"P0 {name}"


def basin_figure(basin):
    """The map: looks to converge as colour; grey where the loop did not converge within
    ``max_looks``; black dots where a 1e-12 perturbation changes the looks (round-off decides
    them); the diagram's sample as circles (agrees with the twin) or crosses (differs)."""
    from matplotlib import colormaps

    fig = new_figure(figsize=(7.4, 6.0))
    ax = fig.add_subplot(1, 1, 1)
    looks = np.where(basin.looks >= 0, basin.looks, np.nan).astype(float)
    half_a, half_b = 0.5 * (basin.a[1] - basin.a[0]), 0.5 * (basin.b[1] - basin.b[0])  # cells centred on the starts
    extent = (basin.a[0] - half_a, basin.a[-1] + half_a, basin.b[0] - half_b, basin.b[-1] + half_b)
    cmap = colormaps["viridis"].with_extremes(bad="0.65")
    image = ax.imshow(looks, origin="lower", extent=extent, aspect="auto", cmap=cmap, interpolation="nearest")
    fig.colorbar(image, ax=ax, label="looks to converge")
    stride = max(1, int(np.ceil(max(basin.looks.shape) / 250)))  # at most ~250 x 250 dots drawn
    rows, columns = np.nonzero(basin.sensitive[::stride, ::stride])
    if rows.size:
        ax.plot(basin.a[::stride][columns], basin.b[::stride][rows], ".", color="k", markersize=1.5)
    for check in basin.checks:
        agree = check["twin"] == check["diagram"]
        style = {"marker": "o" if agree else "x", "color": "w" if agree else "r"}
        if "refused" in check:
            style = {"marker": "^", "color": "0.85"}
        ax.plot(check["a"], check["b"], linestyle="none", markersize=7, mew=1.5, mfc="none", **style)
    ax.set_xlabel(_label(basin.coordinates[0]))
    ax.set_ylabel(_label(basin.coordinates[1]))
    summary = basin.summary()
    ax.set_title(
        f"looks to converge, policy {basin.policy}, theta0 = {basin.theta0:g} rad "
        f"({summary['starts']:,} starts; {100 * summary['converged_fraction']:.1f} % converged "
        f"within {basin.steps})",
        fontsize=9,
    )
    check = summary["diagram_check"]
    refused = (
        f"; triangles: {check['refused']} the diagram refuses (not measurable at theta0)" if check["refused"] else ""
    )
    notes = [
        "grey: not converged within the looks allowed",
        f"circles / crosses: the Drake diagram agrees / differs ({check['agree']} of {check['ran']} agree){refused}",
    ]
    fraction = summary["roundoff_sensitive_fraction"]
    if fraction > 0.0:
        notes.append(
            f"black dots: {100 * fraction:.2f} % of starts change their looks under a "
            f"{summary['roundoff_perturbation']:g} perturbation: round-off, not the start, decides them"
        )
    else:
        notes.append("no start changes its looks under a 1e-12 perturbation")
    fig.text(0.01, 0.01, "\n".join(notes), fontsize=7.5, va="bottom")
    fig.subplots_adjust(bottom=0.2)
    return fig


def write_basin(basin, out_dir, force=False):
    """Write basin.json, basin.csv and basin.png into ``out_dir`` (staged whole, the ``analyse``
    command's folder); return the summary."""
    summary = basin.summary()
    with staged_folder(out_dir, "analyse", force=force) as folder:
        with open(os.path.join(folder, "basin.json"), "w", encoding="utf-8") as stream:
            json.dump(summary, stream, indent=2)
        A, B = np.meshgrid(basin.a, basin.b)
        table = np.column_stack(
            [A.ravel(), B.ravel(), basin.looks.ravel(), basin.looks.ravel() >= 0, basin.sensitive.ravel()]
        )
        header = ",".join([*basin.coordinates, "looks", "converged", "roundoff_sensitive"])
        np.savetxt(
            os.path.join(folder, "basin.csv"),
            table,
            delimiter=",",
            header=header,
            comments="",
            fmt=["%.17g", "%.17g", "%d", "%d", "%d"],
        )
        save_png(basin_figure(basin), os.path.join(folder, "basin.png"))
    _logger.info("wrote %s", out_dir)
    return summary
