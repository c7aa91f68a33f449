"""Image measurements from pixels (paper sec. 5, Fig. 8): crossing points, segments, endpoints.

Only horizontal image lines every ``spacing`` pixels are read. A rod's *crossing point* on a line
is the centre of its longest run of pixels there; a straight segment u = a v + b is fitted
through a rod's crossing points (least squares). Pixel coordinates are Drake's: u to the right,
v down, pixel i covering [i, i + 1) (its centre at i + 0.5; checked against the analytic
projection of the rendered pipe's axis, which this convention matches to 0.05 px). The paper's
image coordinates are (ix, iy) = (-(u - cx), -(v - cy))
(:func:`to_paper`), and the paper's slope (ix - ix0) / (iy - iy0) equals du / dv = a.

Endpoints: a rod's end cap (radius R in the image, measured from the runs) projects to an ellipse
around the axis end with semi-axes R (across the image axis) and R |sin e| (along it), e the
angle between the viewing ray and the plane normal to the rod. The extreme row of the rod's
pixels therefore lies sqrt((R sin phi)^2 + (R sin e cos phi)^2) beyond the axis end (phi the
image tilt). We take e as the ray's elevation, known from the row (assuming the rod is not tilted
towards or away from the camera, the one direction a single image cannot tell): the endpoint is
then within a pixel of the true projection for tilts of a few degrees towards the camera; a tilt
tau towards the camera leaves a bias of up to R |sin tau| px, which the loop absorbs like any
other calibration error.

Measurements of the two stages:
- alignment: goal = the point ``goal_offset`` px above the pipe's upper endpoint on the pipe's
  image axis; moving point = the rod's lower endpoint.
- insertion: moving point = the rod's lowest crossing point; goal = the pipe's uppermost
  crossing point for iy (their iy difference stays about one line spacing, so the same
  controller keeps pushing the rod down), and for ix the pipe's image axis *on the rod's line*.
  The paper takes both coordinates from the pipe's crossing point; when the pipe's image is
  tilted (slope a), that puts the goal a * (v_rod - v_pipe), often 5-10 px, off the pipe's
  axis and drives the rod off it by as much (several millimetres here, more than the 2 mm
  clearance). Reading ix on the same line removes that bias.
E = (ix_moving - ix_goal, iy_moving - iy_goal, a_rod - a_pipe).
"""

from dataclasses import dataclass

import numpy as np

ALIGNMENT, INSERTION = 0, 1


@dataclass
class Segment:
    """A rod's image: crossing points (v, u) and the fitted line u = slope v + offset."""

    points: np.ndarray
    slope: float
    offset: float
    radius: float
    first_row: int
    last_row: int

    def u_at(self, v):
        return self.slope * v + self.offset

    def _cap_extent(self, v, focal, center_v):
        phi = np.arctan(self.slope)
        elevation = np.arctan((v - center_v) / focal)
        return self.radius * np.hypot(np.sin(phi), np.sin(elevation) * np.cos(phi))

    def upper_end(self, focal=np.inf, center_v=0.0):
        """The axis end at the top of the image (smallest v)."""
        v = float(self.first_row)  # the top edge of the first row
        v = v + self._cap_extent(v, focal, center_v)
        return np.array([self.u_at(v), v])

    def lower_end(self, focal=np.inf, center_v=0.0):
        """The axis end at the bottom of the image (largest v)."""
        v = self.last_row + 1.0  # the bottom edge of the last row
        v = v - self._cap_extent(v, focal, center_v)
        return np.array([self.u_at(v), v])


@dataclass
class CrossingMeasurement:
    """E, whether it is valid (and why not), and what was seen, for figures."""

    E: np.ndarray
    valid: bool
    reason: str = ""
    rod: Segment = None
    pipe: Segment = None
    moving: np.ndarray = None
    goal: np.ndarray = None


def longest_run_centres(mask_row):
    """(centre, length) of the longest run of True in a 1-D bool array, or None (pixel i
    covers [i, i + 1))."""
    if not mask_row.any():
        return None
    padded = np.concatenate([[False], mask_row, [False]])
    edges = np.flatnonzero(np.diff(padded.astype(np.int8)))
    starts, ends = edges[0::2], edges[1::2]
    k = int(np.argmax(ends - starts))
    return 0.5 * (starts[k] + ends[k]), float(ends[k] - starts[k])


# Runs shorter than this are specks, not a rod; crossing points further than OUTLIER px from
# the first fit are dropped before the second.
MIN_RUN = 2
OUTLIER = 1.5


def crossing_points(mask, spacing=20, first_line=10, min_run=MIN_RUN):
    """Crossing points (v, u) and run lengths of a mask with the pixel rows first_line + k
    spacing (whose centres are at v = row + 0.5); runs shorter than ``min_run`` are ignored."""
    points, lengths = [], []
    for row in range(first_line, mask.shape[0], spacing):
        run = longest_run_centres(mask[row])
        if run is not None and run[1] >= min_run:
            points.append((row + 0.5, run[0]))
            lengths.append(run[1])
    return np.array(points).reshape(-1, 2), np.array(lengths)


def fit_segment(mask, spacing=20, first_line=10, min_points=2, crossings=None, origin=(0, 0)):
    """The :class:`Segment` of a rod's mask, or None with fewer than ``min_points`` crossings.

    Crossing points whose run is shorter than 0.85 of the median (lines through an end cap) are
    dropped; then two least-squares passes (outliers beyond OUTLIER px dropped); the segment's extent is that
    of the mask's pixels within R + 2 px of the fitted line, so stray pixels elsewhere do not
    move the endpoints. ``crossings``: (points (n, 2) as (v, u), run lengths (n,)) [px] found
    otherwise (the colour image's sub-pixel ones, :mod:`partial_servo.cell.colour_image`), or
    None: :func:`crossing_points` of the mask. ``origin``: the image's (row, column) of
    ``mask[0, 0]`` when ``mask`` is a box of the image (with ``crossings`` only)."""
    if crossings is None and tuple(origin) != (0, 0):
        raise ValueError("fit_segment: a mask that is a box of the image needs its crossings")
    points, lengths = crossing_points(mask, spacing, first_line) if crossings is None else crossings
    if points.shape[0] < min_points:
        return None
    # A line through an end cap cuts a short run whose centre is off the axis: drop it.
    full = lengths >= 0.85 * median(lengths)
    if full.sum() >= min_points:
        points, lengths = points[full], lengths[full]
    slope, offset = np.polyfit(points[:, 0], points[:, 1], 1)
    keep = np.abs(points[:, 1] - (slope * points[:, 0] + offset)) <= OUTLIER
    if keep.sum() >= min_points and not keep.all():
        points, lengths = points[keep], lengths[keep]
        slope, offset = np.polyfit(points[:, 0], points[:, 1], 1)
    radius = 0.5 * float(median(lengths)) * np.cos(np.arctan(slope))
    ys, xs = np.nonzero(mask)
    ys, xs = ys + origin[0], xs + origin[1]
    near = np.abs(xs + 0.5 - (slope * (ys + 0.5) + offset)) <= radius / np.cos(np.arctan(slope)) + 2.0
    rows = ys[near]
    return Segment(
        points=points,
        slope=float(slope),
        offset=float(offset),
        radius=radius,
        first_row=int(rows.min()),
        last_row=int(rows.max()),
    )


def median(values):
    """``np.median`` of a short 1-D array (the same number: the middle one, or the mean of the
    two middle ones), without its general machinery (ten times its cost on a dozen values)."""
    ordered = np.sort(values)
    middle = ordered.size // 2
    return ordered[middle] if ordered.size % 2 else (ordered[middle - 1] + ordered[middle]) / 2.0


def to_paper(point_uv, center, aspect=1.0):
    """Drake pixel (u, v) -> paper image (ix, iy) relative to the principal point (cx, cy), in
    units of the columns' pixels: iy = -(v - cy) ``aspect``, with aspect = fx / fy (1 for square
    pixels), so that the paper's single focal length is fx."""
    return np.array([-(point_uv[0] - center[0]), -(point_uv[1] - center[1]) * aspect])


def measure(
    labels,
    rod_label,
    pipe_label,
    stage,
    center,
    focal,
    spacing=20,
    first_line=10,
    goal_offset=80.0,
    border=2,
    aspect=1.0,
):
    """The image error of one label image (H, W) for the given stage.

    Returns:
        :class:`CrossingMeasurement`; not valid (E = 0) when a rod has fewer than two crossing
        points, touches the image border at the end that is used, or is hidden.
    """
    rod = fit_segment(labels == rod_label, spacing, first_line)
    pipe = fit_segment(labels == pipe_label, spacing, first_line)
    return measure_segments(rod, pipe, labels.shape, stage, center, focal, goal_offset, border, aspect)


def measure_segments(rod, pipe, shape, stage, center, focal, goal_offset=80.0, border=2, aspect=1.0):
    """The image error of the stage from the two rods' :class:`Segment` (or None where a rod has
    fewer than two crossing points) in an image of ``shape`` (H, W) [px]: :func:`measure`'s
    rule, whatever image the segments were found in. ``focal`` is fx and ``aspect`` fx / fy
    (:func:`to_paper`): E is in fx-pixels, its slope the paper's d ix / d iy, and
    ``goal_offset`` (px) is measured in fx-pixels too.

    Returns:
        :class:`CrossingMeasurement`, as :func:`measure`.
    """
    height, width = shape[:2]
    zero = np.zeros(3)
    if rod is None:
        return CrossingMeasurement(zero, False, "rod: fewer than two crossing points", rod, pipe)
    if pipe is None:
        return CrossingMeasurement(zero, False, "pipe: fewer than two crossing points", rod, pipe)
    if stage == ALIGNMENT:
        if rod.last_row >= height - border:
            return CrossingMeasurement(zero, False, "rod's lower end out of view", rod, pipe)
        if pipe.first_row <= border:
            return CrossingMeasurement(zero, False, "pipe's upper end out of view", rod, pipe)
        moving = rod.lower_end(focal / aspect, center[1])
        top = pipe.upper_end(focal / aspect, center[1])
        goal_v = top[1] - goal_offset / aspect
        goal = np.array([pipe.u_at(goal_v), goal_v])
    else:
        moving = rod.points[np.argmax(rod.points[:, 0]), ::-1]  # lowest crossing (u, v)
        uppermost = pipe.points[np.argmin(pipe.points[:, 0]), ::-1]  # uppermost crossing (u, v)
        goal = np.array([pipe.u_at(moving[1]), uppermost[1]])
    if not (0 <= moving[0] < width):
        return CrossingMeasurement(zero, False, "rod's end out of view", rod, pipe)
    m, g = to_paper(moving, center, aspect), to_paper(goal, center, aspect)
    E = np.array([m[0] - g[0], m[1] - g[1], (rod.slope - pipe.slope) / aspect])
    return CrossingMeasurement(E, True, "", rod, pipe, moving, goal)


# ---------------------------------------------------------------------------------------------
# The cell's two rules around the measurement: when alignment turns into insertion, and how the
# insertion's vertical move is made. Pure functions of numbers, unit-tested.


@dataclass(frozen=True)
class AlignmentRun:
    """The stage and the current run of aligned images: their count and the lowest and highest
    camera angle among them [rad]."""

    stage: int = ALIGNMENT
    count: int = 0
    theta_low: float = 0.0
    theta_high: float = 0.0


def next_stage(run, E, valid, theta, alignment, confirmed=True):
    """The stage switch (paper sec. 5): from alignment to insertion once |ix| < ``alignment.px``
    and |i_alpha| < ``alignment.slope`` on ``alignment.steps`` consecutive images whose camera
    angles span at least ``alignment.span``. One view cannot tell an error along its optical
    axis, so the switch needs the views of several angles (Theorem 1's spanning condition, in
    the small); the cell's camera sweeps on while such a run lasts (the final check). iy, the
    height above the goal, is not checked: it does not matter for the entry (the insertion
    pushes down anyway), and the rods' thickness biases the rendered iy by up to 5 px from view
    to view, which broke the runs of aligned views as the camera swept. An unmeasurable image
    neither extends nor breaks a run; the insertion stage is final.

    Args:
        run: :class:`AlignmentRun` before this image; E: (3,) its image error; valid: whether
        E was measured; theta: its camera angle [rad]; alignment: the scenario's
        :class:`partial_servo.scenario.Alignment`; confirmed: a further condition on the image
        being aligned (the fewest-looks controller's: the estimate agrees).

    Returns:
        The :class:`AlignmentRun` after this image.
    """
    if run.stage != ALIGNMENT or not valid:
        return run
    close = confirmed and abs(E[0]) < alignment.px and abs(E[2]) < alignment.slope
    if not close:
        return AlignmentRun(ALIGNMENT, 0, run.theta_low, run.theta_high)
    if run.count == 0:
        low, high = theta, theta
    else:
        low, high = min(run.theta_low, theta), max(run.theta_high, theta)
    count = run.count + 1
    stage = INSERTION if count >= alignment.steps and high - low >= alignment.span else ALIGNMENT
    return AlignmentRun(stage, count, low, high)


def push_along_rod(move, rod_slopes):
    """The insertion's move with its vertical part dY made along the rod's own axis: dY (alpha,
    1, beta) instead of dY (0, 1, 0). A pure vertical push into a tilted pipe drifts off its axis
    by (alpha_d, beta_d) dY per step, which the image loop can only correct in the directions the
    current view sees; the robot knows its rod's direction (alpha, beta) from its joints.

    Args:
        move: (5,) dP = (dX, dY, dZ, dalpha, dbeta); rod_slopes: the rod's (alpha, beta).

    Returns:
        (5,) the move with dX += dY alpha and dZ += dY beta.
    """
    move = np.array(move, dtype=float)
    move[0] += move[1] * rod_slopes[0]
    move[2] += move[1] * rod_slopes[1]
    return move
