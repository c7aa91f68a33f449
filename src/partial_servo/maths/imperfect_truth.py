"""The imperfect truth's draws: how the true robot, turntable and camera differ from what is
commanded and from the ideal image, as pure functions of the run's seed.

Five knobs (the scenario's ``robot.move_error``, ``robot.move_noise``, ``camera.step_error``,
``camera.outlier_probability`` with ``camera.outlier_px``, and ``camera.dropout_probability``),
each with its own stream of random numbers:

- a systematic gain, drawn once per run: the executed move is dP_i (1 + g_i) with one g_i per
  pose component, the executed camera step dtheta (1 + g), g uniform in [-error, error]
  (:func:`systematic_gains`);
- per look j: the move's absolute Gaussian noise n_j (:func:`move_noise`), the image outlier
  (:func:`image_outlier`: with the probability, one image point of the moving object is off by
  ``outlier_px`` in a uniformly random direction) and the dropout (:func:`image_dropped`: the
  image is not measurable).

Every draw comes from ``numpy.random.default_rng([seed, stream, ...])`` with the knob's own
stream number (:data:`STREAMS`) and, for the per-look draws, the camera's index and j: the same
seed gives the same run, step j's draw depends only on (seed, knob, camera, j) (not on the
other knobs, nor on how many steps ran before), and a knob at 0 draws nothing. The pixel
noise (``camera.pixel_noise``, :func:`pixel_noise`) and the robot cell's grey-level noise on its
rendered colour images (``camera.image_noise``, :func:`image_noise`) are drawn the same way. The Drake
systems (:mod:`partial_servo.systems.look_and_move_robot`,
:mod:`partial_servo.systems.turntable_camera`, :mod:`partial_servo.systems.image_corruption`)
and the numpy twin (:mod:`partial_servo.analysis.numpy_loop`) call these same functions, so the
two agree draw for draw (the twin's batches draw their pixel noise from one generator for all
trials instead: the same distribution, other numbers).

Functions return float arrays (the draws are numbers, never AutoDiffXd).
"""

import functools
import math
import sys

import numpy as np

# The stream of each knob in default_rng([seed, stream, ...]); numbers fixed for good, so that
# a run stays the same when another knob is added.
STREAMS = {
    "robot.move_error": 1,
    "robot.move_noise": 2,
    "camera.step_error": 3,
    "camera.outlier_probability": 4,
    "camera.dropout_probability": 5,
    "camera.pixel_noise": 6,
    "camera.image_noise": 7,
}


def _generator(seed, name, *indices):
    return np.random.default_rng([int(seed), STREAMS[name], *(int(i) for i in indices)])


def systematic_gains(error, seed, name, size):
    """(size,) the per-run multipliers 1 + g_i, g_i uniform in [-error, error], drawn once from
    the stream of the knob ``name`` (``robot.move_error`` or ``camera.step_error``); all ones
    for ``error`` 0.

    Args:
        error: the knob's relative bound, in [0, 1).
        seed: the run's seed (``camera.seed``).
        name: the knob's path (a key of :data:`STREAMS`).
        size: how many multipliers (the pose size for the move, 1 for the camera step).
    """
    if error == 0.0:
        return np.ones(size)
    return 1.0 + error * (2.0 * _generator(seed, name).random(size) - 1.0)


def move_noise(std, seed, j, size):
    """(size,) the absolute Gaussian noise of move j, std ``std`` on every pose component ([m]
    on the positions, the same number on the rod's slopes); zeros for ``std`` 0."""
    if std == 0.0:
        return np.zeros(size)
    return std * _generator(seed, "robot.move_noise", j).standard_normal(size)


def pixel_noise(std, seed, j, size, camera=0):
    """(size,) the Gaussian pixel noise of image j of camera ``camera`` [px], std ``std``
    (``camera.pixel_noise``); zeros for ``std`` 0. One draw per image: the image logged at
    look j and the image the controller's update used are the same."""
    if std == 0.0:
        return np.zeros(size)
    return std * _generator(seed, "camera.pixel_noise", camera, j).standard_normal(size)


# The uniform draws behind image_noise's inverse CDF: 16-bit integers, so each grey-level
# offset's probability is exact to 2**-16 (the tails beyond |offset| where the normal's
# probability is below 2**-17 are not drawn: 4.3 std).
_NOISE_BITS = 16


@functools.lru_cache(maxsize=16)
def _rounded_normal_table(std):
    """(2**16,) int16: offset k of the rounded Gaussian rint(std Z) at each 16-bit uniform u, by
    inverse CDF: k such that Phi((k - 1/2) / std) <= (u + 1/2) / 2**16 < Phi((k + 1/2) / std)."""
    reach = int(math.ceil(8.0 * std)) + 1
    offsets = np.arange(-reach, reach + 1)
    upper = np.array([0.5 * (1.0 + math.erf((k + 0.5) / (std * math.sqrt(2.0)))) for k in offsets])
    levels = (np.arange(2**_NOISE_BITS) + 0.5) / 2**_NOISE_BITS
    table = (offsets[0] + np.searchsorted(upper, levels, side="right")).astype(np.int16)
    table.flags.writeable = False
    return table


def image_noise(std, seed, j, shape, camera=0):
    """``shape`` int16 array: the Gaussian noise of rendered image j of camera ``camera``, std
    ``std`` [grey levels] (``camera.image_noise``), rounded to whole grey levels, to be added to
    each colour channel; zeros for ``std`` 0. Image j's noise depends only on (seed, j, camera).

    A rendered image is whole grey levels x, and rint(x + std Z) = x + rint(std Z): so the noisy
    image is x plus the rounded noise K = rint(std Z), drawn here directly, by its inverse CDF
    from 16-bit uniform integers (:func:`_rounded_normal_table`; each P(K = k) exact to 2**-16),
    several times cheaper than drawing std Z in floating point and rounding
    (docs/PERFORMANCE.md, "The tight cell's campaign"). :func:`image_noise_draws` gives the
    same numbers as (uniforms, table), for a caller that needs only some of them."""
    if std == 0.0:
        return np.zeros(shape, dtype=np.int16)
    uniform, table = image_noise_draws(std, seed, j, shape, camera)
    return np.take(table, uniform)


def image_noise_draws(std, seed, j, shape, camera=0):
    """(uniform, table): :func:`image_noise`'s draws before the inverse CDF, so that
    ``table[uniform[key]]`` is ``image_noise(std, seed, j, shape, camera)[key]`` for any index
    ``key``; ``uniform`` (``shape`` uint16), ``table`` (2**16,) int16 (``std`` > 0).

    The uniforms are ``Generator.integers(0, 2**16, shape, dtype=uint16)`` of the image's stream.
    For the full 16-bit range numpy's bounded integers take each 64-bit output of PCG64 as four
    16-bit numbers, lowest bits first; on a little-endian machine that is ``random_raw``'s
    outputs viewed as uint16, which skips the per-number loop (about 2x cheaper; tested equal
    in tests/test_colour_image.py). A big-endian machine draws through ``integers``."""
    generator = _generator(seed, "camera.image_noise", camera, j)
    size = math.prod(shape)
    if sys.byteorder == "little" and size % 4 == 0:
        uniform = generator.bit_generator.random_raw(size // 4).view(np.uint16).reshape(shape)
    else:
        uniform = generator.integers(0, 2**_NOISE_BITS, shape, dtype=np.uint16)
    return uniform, _rounded_normal_table(float(std))


def image_outlier(probability, px, seed, j, noise_size, point_size, camera=0):
    """(noise_size,) the outlier of image j of camera ``camera``, to be added to the pixel noise
    of the moving object's image points (the rod: (ix, iy) of its lower, then its upper
    endpoint; the point task: its ix): zeros unless the image is an outlier (with
    ``probability``); then one point, chosen uniformly, is off by ``px`` pixels in a uniform
    direction: angle phi, (px cos phi, px sin phi) for a 2-D image point; +-px for the point
    task's 1-D image line (its two directions).

    Args:
        probability: per image, in [0, 1]; px: the outlier's distance [px].
        seed: the run's seed; j: the image (step) index; camera: the camera's index (0 for the
            turntable camera; the stereo pair's cameras draw apart).
        noise_size: the pixel noise's size; point_size: the coordinates of one image point in it
            (:attr:`partial_servo.maths.tasks.Task.point_size`).
    """
    offset = np.zeros(noise_size)
    if probability == 0.0:
        return offset
    chance, which, direction = _generator(seed, "camera.outlier_probability", camera, j).random(3)
    if chance >= probability:
        return offset
    point = min(int(which * (noise_size // point_size)), noise_size // point_size - 1)
    if point_size == 1:
        offset[point] = px if direction < 0.5 else -px
    else:
        angle = 2.0 * math.pi * direction
        offset[point * point_size : point * point_size + 2] = (px * math.cos(angle), px * math.sin(angle))
    return offset


def image_dropped(probability, seed, j, camera=0):
    """Whether image j of camera ``camera`` is lost (not measurable, as for an occluded view),
    with ``probability``; never for ``probability`` 0."""
    if probability == 0.0:
        return False
    return bool(_generator(seed, "camera.dropout_probability", camera, j).random() < probability)
