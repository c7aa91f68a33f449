"""Crossing points from the rendered colour image (paper sec. 5: the camera gives intensities).

The label image of the renderer is a perfect segmentation that no camera gives; this module
finds the same crossing points, segments and endpoints (:mod:`partial_servo.cell.crossing_points`)
in an RGBA image (H, W, 4) uint8, with grey-level noise where the scenario asks for it
(:func:`noisy_image`).

Pixels: u to the right, v down, pixel i covering [i, i + 1) (as in
:mod:`partial_servo.cell.crossing_points`). Colours are RGB in grey levels [0, 255].

Classification. The renderer shades each object's diffuse colour c (Rgba in [0, 1]) by a
Lambertian factor s in (0, 1]: a pixel of the object is s c 255, whatever its shading, a
multiple of c. A pixel is the object's (*pure*) when its colour's direction is within
:data:`MAX_ANGLE` of c's and its component along c is at least :data:`MIN_LEVEL` (below that
the direction is noise). The rod (red) and the pipe (blue) are the only objects of their hue in
the cell: the background (light blue, about (204, 229, 255)), the grey arm and the dark
platter (0.20, 0.30, 0.55: 8.9 degrees from the pipe's blue) are neither.

The renderer (VTK) samples each pixel at its centre, as the label image does, then smooths
the silhouettes' steps (a few pixels along each edge blend the two sides; seen in its renders):
blended pixels inside an object, gaps of at most :data:`MAX_GAP` pixels in a row, are closed.

Edges. Where an object's silhouette crosses a pixel, the renderer's pixel mixes the object and
what lies beside it. On each scan line a run of pure pixels [start, end) is extended on each
side by the coverage of the :data:`EDGE_WINDOW` pixels beyond it: pixel k's coverage t_k is the
least-squares fraction of ``mixed = t inside + (1 - t) outside`` (:func:`coverage`), with
``inside`` the run's last pixel on that side and ``outside`` the first pixel beyond the window.
So the left edge is start - sum t_k, the right edge end + sum t_k (sub-pixel; a box-filtered
straight edge gives its exact position). A pixel whose shading darkens it towards the limb of
the cylinder is still pure (its direction is c's), so the darkening does not move the edge.
Near the image border (no pixel beyond the window) the edge stays at the run's pixel boundary.
"""

import numpy as np

from partial_servo.cell.crossing_points import MIN_RUN, fit_segment, measure_segments
from partial_servo.maths import imperfect_truth

# A pixel is an object's when its colour is within this angle of the object's colour [rad]
# (the platter's blue is 0.155 rad from the pipe's; 2 grey levels of noise turn the pipe's
# darkest limb pixels, about 95 grey levels long, by 0.03 rad) and its component along the
# object's colour is at least MIN_LEVEL [grey levels].
MAX_ANGLE = 0.07
MIN_LEVEL = 30.0
# The pixels beyond a run's end whose coverage extends it; inside and outside colours closer
# than MIN_CONTRAST [grey levels] give no coverage.
EDGE_WINDOW = 2
MIN_CONTRAST = 20.0
# Gaps of at most this many pixels inside a row's run are closed (:func:`close_row_gaps`).
MAX_GAP = 2


def object_mask(rgb, colour, max_angle=MAX_ANGLE, min_level=MIN_LEVEL):
    """(H, W) bool: the pixels of an image (H, W, 3+) [grey levels] whose colour is a shade of
    ``colour`` (3+,) (RGB in [0, 1]; an alpha is ignored): within ``max_angle`` [rad] of its
    direction and at least ``min_level`` [grey levels] along it."""
    red, green, blue = (np.asarray(rgb)[..., k].astype(np.float32) for k in range(3))
    direction = np.asarray(colour, dtype=np.float64)[:3]
    d = (direction / np.linalg.norm(direction)).astype(np.float32)
    along = d[0] * red + d[1] * green + d[2] * blue
    squared = red * red + green * green + blue * blue
    squared *= np.float32(np.cos(max_angle) ** 2)
    return close_row_gaps((along >= min_level) & (along * along >= squared))


def close_row_gaps(mask, gap=MAX_GAP):
    """(H, W) bool: ``mask`` with every run of at most ``gap`` False pixels between two True
    pixels of the same row set True (the renderer's edge smoothing blends a few pixels inside
    an object where its silhouette steps past another's; they are not pure, but the object's)."""
    closed = mask.copy()
    for shift in range(2, gap + 2):
        bridged = mask[:, :-shift] & mask[:, shift:]
        for k in range(1, shift):
            closed[:, k : k + bridged.shape[1]] |= bridged
    return closed


def covered_mask(rgb, pure, min_contrast=MIN_CONTRAST):
    """(H, W) bool: the ``pure`` pixels (H, W) of an object, and each pixel next to one (its
    left, right, upper or lower neighbour) that the object covers at least half: the coverage
    (:func:`coverage`) of its colour between that pure neighbour's and the colour of the pixel
    on its other side is at least 0.5. The renderer samples pixel centres and smooths by at
    most half a pixel, so this is the label image's silhouette (a pixel whose centre is on the
    object) to within the blended pixels that it misjudges. ``rgb`` (H, W, 3+) [grey levels].
    Only the pixels around the silhouette are read (:func:`grown_silhouette` of its box)."""
    covered = pure.copy()
    rows, cols = np.nonzero(pure)
    if rows.size == 0:
        return covered
    grown, (top, left) = covered_box(rgb, rows, cols, pure.shape, min_contrast)
    covered[top : top + grown.shape[0], left : left + grown.shape[1]] = grown
    return covered


def covered_box(rgb, rows, cols, shape, min_contrast=MIN_CONTRAST):
    """(mask (h, w) bool, (top, left)): :func:`covered_mask` of the pure pixels (rows, cols) (each
    (n,) int, n > 0) of an image of ``shape``, in the :func:`silhouette_box` of those pixels (the
    only place it can differ from False), and that box's corner in the image."""
    top, bottom, left, right = silhouette_box(rows, cols, shape)
    pure = np.zeros((bottom - top, right - left), dtype=bool)
    pure[rows - top, cols - left] = True
    return grown_silhouette(_pixels(rgb)[top:bottom, left:right], pure, min_contrast), (top, left)


def silhouette_box(rows, cols, shape, margin=2):
    """(top, bottom, left, right): the box [top, bottom) x [left, right) of the pixels (rows,
    cols) (each (n,) int, n > 0) with ``margin`` pixels around them, within an image of
    ``shape`` (H, W, ...): where :func:`grown_silhouette` adds pixels and reads their sides."""
    return (
        max(int(rows.min()) - margin, 0),
        min(int(rows.max()) + margin + 1, shape[0]),
        max(int(cols.min()) - margin, 0),
        min(int(cols.max()) + margin + 1, shape[1]),
    )


def grown_silhouette(image, pure, min_contrast=MIN_CONTRAST):
    """(h, w) bool: :func:`covered_mask`'s rule inside one box: the ``pure`` pixels (h, w) and
    their half-covered neighbours, from the box's pixels ``image`` (h, w, 3+) [grey levels]
    (:func:`silhouette_box` of the pure pixels, so that every pixel read is in it)."""
    grown = pure.copy()
    height, width = pure.shape
    for axis, step in ((0, 1), (0, -1), (1, 1), (1, -1)):
        # pixel x, its pure neighbour x + step, the pixel x - step on its other side
        neighbour_pure = np.zeros_like(pure)
        if axis == 0:
            neighbour_pure[max(-step, 0) : height - max(step, 0)] = pure[max(step, 0) : height - max(-step, 0)]
        else:
            neighbour_pure[:, max(-step, 0) : width - max(step, 0)] = pure[:, max(step, 0) : width - max(-step, 0)]
        rows, cols = np.nonzero(neighbour_pure & ~pure)
        dv, du = (step, 0) if axis == 0 else (0, step)
        keep = (rows - dv >= 0) & (rows - dv < height) & (cols - du >= 0) & (cols - du < width)
        rows, cols = rows[keep], cols[keep]
        mixed = image[rows, cols, :3].astype(np.float32)
        inside = image[rows + dv, cols + du, :3].astype(np.float32)
        outside = image[rows - dv, cols - du, :3].astype(np.float32)
        difference = inside - outside
        squared = np.einsum("nk,nk->n", difference, difference)
        t = np.einsum("nk,nk->n", mixed - outside, difference) / np.maximum(squared, 1e-6)
        add = (squared >= min_contrast * min_contrast) & (t >= 0.5)
        grown[rows[add], cols[add]] = True
    return grown


def band_mask(rgb, colour, slope, offset, half_width):
    """(H, W) bool: :func:`object_mask` of the pixels of ``rgb`` (H, W, 3+) within ``half_width``
    [px] (along the row) of the line u = slope v + offset, False elsewhere: the mask where a rod
    whose line is known can be, without classifying the whole image (:func:`band_pixels`)."""
    rows, cols = band_pixels(rgb, colour, slope, offset, half_width)
    mask = np.zeros(np.shape(rgb)[:2], dtype=bool)
    mask[rows, cols] = True
    return mask


def band_pixels(rgb, colour, slope, offset, half_width):
    """(rows, cols), each (n,) int: the pixels of :func:`band_mask`, which only these are read for."""
    height, width = np.shape(rgb)[:2]
    v = np.arange(height) + 0.5
    low = np.floor(slope * v + offset - half_width).astype(int)
    cols = low[:, None] + np.arange(int(np.ceil(2.0 * half_width)) + 2)[None, :]
    inside = (cols >= 0) & (cols < width)
    cols = np.clip(cols, 0, width - 1)
    rows = np.broadcast_to(np.arange(height)[:, None], cols.shape)
    pure = object_mask(gather(rgb, rows * width + cols), colour) & inside  # each row a run of columns
    return rows[pure], cols[pure]


def coverage(mixed, inside, outside, min_contrast=MIN_CONTRAST):
    """The fraction t in [0, 1] of a pixel covered by the object: the least-squares t of
    ``mixed = t inside + (1 - t) outside`` (colours (3,) [grey levels]); 0 where inside and
    outside differ by less than ``min_contrast`` grey levels (no edge to see)."""
    difference = inside - outside
    squared = float(difference @ difference)
    if squared < min_contrast * min_contrast:
        return 0.0
    return float(np.clip((mixed - outside) @ difference / squared, 0.0, 1.0))


def run_edges(row, start, end, window=EDGE_WINDOW):
    """The sub-pixel edges (left, right) [px] of the run of pure pixels [start, end) of an image
    row (W, 3) [grey levels]: the run's boundaries extended by the coverage of the ``window``
    pixels beyond each (see the module's docstring); a boundary with fewer than ``window`` + 1
    pixels beyond it, before the image border, stays where it is."""
    width = row.shape[0]
    left, right = float(start), float(end)
    if start - window - 1 >= 0:
        inside, outside = row[start], row[start - window - 1]
        left -= sum(coverage(row[k], inside, outside) for k in range(start - window, start))
    if end + window < width:
        inside, outside = row[end - 1], row[end + window]
        right += sum(coverage(row[k], inside, outside) for k in range(end, end + window))
    return left, right


def coverages(mixed, inside, outside, min_contrast=MIN_CONTRAST):
    """(n,) float: :func:`coverage` of n pixels at once (colours (n, 3) float32 [grey levels]).
    The same numbers: whole grey levels make each dot product an exact integer in float32, and
    t is that integer's float32 quotient, clipped, as :func:`coverage` computes it."""
    difference = inside - outside
    squared = np.einsum("nk,nk->n", difference, difference)
    t = np.clip(np.einsum("nk,nk->n", mixed - outside, difference) / np.maximum(squared, 1.0), 0.0, 1.0)
    return np.where(squared.astype(np.float64) < min_contrast * min_contrast, 0.0, t.astype(np.float64))


def runs_edges(lines, line, start, end, window=EDGE_WINDOW):
    """(left, right), each (n,) [px]: :func:`run_edges` of n runs at once, run i the pixels
    [start[i], end[i]) of row ``line[i]`` of ``lines`` (m, W, 3) float32 [grey levels]."""
    width = lines.shape[1]
    left, right = start.astype(np.float64), end.astype(np.float64)
    for side, has_room, edge in ((-1, start - window - 1 >= 0, start), (1, end + window < width, end - 1)):
        line_k, edge_k = line[has_room], edge[has_room]
        inside, outside = lines[line_k, edge_k], lines[line_k, edge_k + side * (window + 1)]
        extension = np.zeros(line_k.size)
        for k in range(window, 0, -1) if side < 0 else range(1, window + 1):  # pixels in run_edges' order
            extension = extension + coverages(lines[line_k, edge_k + side * k], inside, outside)
        if side < 0:
            left[has_room] -= extension
        else:
            right[has_room] += extension
    return left, right


def longest_runs(mask):
    """(line, start, end), each (n,) int: the first longest run of True [start, end) of each row
    of ``mask`` (m, W) bool that has one, rows in order."""
    padded = np.zeros((mask.shape[0], mask.shape[1] + 2), dtype=np.int8)
    padded[:, 1:-1] = mask
    changes = np.diff(padded, axis=1)
    line, start = np.nonzero(changes == 1)
    end = np.nonzero(changes == -1)[1]
    order = np.lexsort((start, start - end, line))  # by row, the longest first, then the leftmost
    first = np.ones(order.size, dtype=bool)
    first[1:] = line[order][1:] != line[order][:-1]
    chosen = order[first]
    return line[chosen], start[chosen], end[chosen]


def colour_crossing_points(rgb, colour, spacing=20, first_line=10, min_run=MIN_RUN):
    """Crossing points (n, 2) as (v, u) and run widths (n,) [px] of the object of ``colour`` (RGB
    in [0, 1]) in ``rgb`` (H, W, 3+) [grey levels], on the pixel rows first_line + k spacing
    (centres v = row + 0.5): on each, the longest run of :func:`object_mask` (runs of fewer
    than ``min_run`` pixels ignored), its edges located by :func:`run_edges`; the crossing
    point is the middle of the two edges. Only those rows are read (all of them at once:
    :func:`longest_runs`, :func:`runs_edges`)."""
    rows = np.arange(first_line, np.shape(rgb)[0], spacing)
    lines = _pixels(rgb)[rows, :, :3].astype(np.float32)
    line, start, end = longest_runs(object_mask(lines, colour))
    long_enough = end - start >= min_run
    line, start, end = line[long_enough], start[long_enough], end[long_enough]
    left, right = runs_edges(lines, line, start, end)
    points = np.stack([rows[line] + 0.5, 0.5 * (left + right)], axis=1)
    return points.reshape(-1, 2), right - left


# The band around a rod's first line whose pixels give its extent: the half run width plus this [px].
BAND_MARGIN = 8.0


def fit_colour_segment(rgb, colour, spacing=20, first_line=10, min_points=2):
    """The :class:`partial_servo.cell.crossing_points.Segment` of the object of ``colour``
    (RGB in [0, 1]) in the colour image ``rgb`` (H, W, 3+) [grey levels], or None with fewer
    than ``min_points`` crossing points: :func:`colour_crossing_points`, then the label image's
    fit (:func:`partial_servo.cell.crossing_points.fit_segment`) with its extent (the endpoints'
    rows) from :func:`covered_mask` of the :func:`band_mask` around a first line through the
    crossing points (the run width / 2 + :data:`BAND_MARGIN` px: the fit's own extent is
    within its radius + 2 px of its line)."""
    points, lengths = colour_crossing_points(rgb, colour, spacing, first_line)
    if points.shape[0] < min_points:
        return None
    slope, offset = np.polyfit(points[:, 0], points[:, 1], 1)
    half = 0.5 * float(np.max(lengths)) * np.hypot(1.0, slope) + BAND_MARGIN
    rows, cols = band_pixels(rgb, colour, slope, offset, half)
    mask, origin = covered_box(rgb, rows, cols, np.shape(rgb))  # covered_mask of the band, in its box
    return fit_segment(mask, spacing, first_line, min_points, crossings=(points, lengths), origin=origin)


def measure_colour(
    rgb, rod_colour, pipe_colour, stage, center, focal, spacing=20, first_line=10, goal_offset=80.0, aspect=1.0
):
    """The image error of one colour image (H, W, 3+) [grey levels] for the given stage: the two
    rods found by their colours (:func:`fit_colour_segment`; RGB in [0, 1]), then the label
    image's rule (:func:`partial_servo.cell.crossing_points.measure_segments`; ``aspect`` fx / fy).

    Returns:
        :class:`partial_servo.cell.crossing_points.CrossingMeasurement`, as
        :func:`partial_servo.cell.crossing_points.measure`.
    """
    rod = fit_colour_segment(rgb, rod_colour, spacing, first_line)
    pipe = fit_colour_segment(rgb, pipe_colour, spacing, first_line)
    return measure_segments(rod, pipe, np.shape(rgb), stage, center, focal, goal_offset, aspect=aspect)


def noisy_image(rgba, std, seed, j, camera=0):
    """The colour image (H, W, 3) uint8 that the measurement reads of the rendered ``rgba``
    (H, W, 3+) uint8: Gaussian noise of std ``std`` [grey levels] added to each colour channel,
    rounded and clipped to [0, 255] (the rounded noise
    :func:`partial_servo.maths.imperfect_truth.image_noise` of image j, seed ``seed``, added to
    the whole grey levels); the image's RGB as it is for ``std`` 0. The whole image:
    :class:`NoisyImage` gives the same pixels where they are read."""
    if std == 0.0:
        return np.asarray(rgba)[..., :3]
    return np.asarray(NoisyImage(rgba, std, seed, j, camera))


class NoisyImage:
    """:func:`noisy_image` of ``rgba`` with the noise added only to the pixels read.

    ``image[key]`` is ``noisy_image(rgba, std, seed, j, camera)[key]`` (uint8), for any numpy
    index ``key`` of an (H, W, 3) array, and :meth:`gather` the pixels of flat indices;
    ``np.asarray(image)`` is the whole noisy image. The crossing-point measurement reads the
    scan lines and a band around each rod, about a sixth of a 640 x 480 image, so the noise is
    drawn (its 16-bit uniforms, which :func:`partial_servo.maths.imperfect_truth.image_noise_draws`
    makes cheaply for the whole image) and turned into grey levels only there: the same image,
    several times cheaper than :func:`noisy_image` (docs/PERFORMANCE.md, "Speed to the limit",
    "The cell's image"). ``rgba`` (H, W, 3+) uint8; ``std`` > 0.

    Attributes:
        shape: (H, W, 3); ndim: 3.
    """

    ndim = 3

    def __init__(self, rgba, std, seed, j, camera=0):
        self._rgba = np.ascontiguousarray(rgba)
        self._rgb = self._rgba[..., :3]
        self.shape = self._rgb.shape
        self._uniform, self._table = imperfect_truth.image_noise_draws(std, seed, j, self.shape, camera)

    def __getitem__(self, key):
        return self._noisy(self._uniform[key], self._rgb[key])

    def gather(self, flat):
        """(flat.shape + (3,)) uint8: the pixels of flat indices ``flat`` (row W + column)."""
        height, width = self.shape[:2]
        uniform = np.take(self._uniform.reshape(height * width, 3), flat, axis=0)
        return self._noisy(uniform, np.take(self._rgba.reshape(height * width, -1), flat, axis=0)[..., :3])

    def _noisy(self, uniform, rgb):
        noisy = self._table[uniform]  # int16 grey-level offsets
        noisy += rgb
        np.clip(noisy, 0, 255, out=noisy)
        return noisy.astype(np.uint8)

    def __array__(self, dtype=None, copy=None):
        image = self[...]
        return image if dtype is None else image.astype(dtype)


def _pixels(rgb):
    """An image to index: a :class:`NoisyImage` as it is (its pixels made where read), else an array."""
    return rgb if isinstance(rgb, NoisyImage) else np.asarray(rgb)


def gather(rgb, flat):
    """(flat.shape + (3,)) uint8: the RGB of the pixels of flat indices ``flat`` (row W +
    column) of an image (H, W, 3+) or :class:`NoisyImage`: ``rgb[flat // W, flat % W, :3]``,
    by ``np.take`` of whole pixels (several times faster than that fancy index)."""
    if isinstance(rgb, NoisyImage):
        return rgb.gather(flat)
    image = np.asarray(rgb)
    height, width = image.shape[:2]
    if not image.flags.c_contiguous:
        return image[flat // width, flat % width, :3]
    return np.take(image.reshape(height * width, -1), flat, axis=0)[..., :3]
