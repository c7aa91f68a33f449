"""Write a run's figures on two cores: a forked process draws some of them while this one draws
the rest.

A kinematic run's four figures cost more than its simulation (about 0.8 s of drawing and
writing against 0.03 s of simulating on the 2-core machine of docs/PERFORMANCE.md), and every
figure is independent of the others. :func:`write_figures` forks once, after matplotlib and the
record are in memory, so the child needs no import and no copy of the record; the two processes
take the figures one at a time from a shared queue, so that a large figure in one does not leave
the other idle:

- The queue is a pipe holding one byte per figure (its index); each process reads one byte at a
  time (a read of one byte from a pipe is atomic) until the pipe is empty.
- The child writes each PNG under a temporary name and renames it into place, so a file that
  exists is whole; it leaves by ``os._exit`` (no ``atexit`` handler, no flush of this process's
  buffers, no ``finally`` of the caller), with 0 if all it took was written.
- Afterwards this process draws every figure whose file is missing (a child that failed or was
  killed): the figures are the same either way, and an error in a figure is raised here, from
  this process, as it would be without the fork.

It forks only where that is safe and useful: on Linux (``os.fork``; macOS's system frameworks
are not fork-safe), with more than one CPU this process may use, with more than one figure, and
while this process runs no other Python thread (CPython's own criterion: from 3.12 it warns of a
fork with more; a fork copies only the calling thread, and a lock another thread held stays
locked in the child). Native threads that Python does not see are the caller's to rule out:
numpy's OpenBLAS pool is fork-safe (it has its own fork handlers), Meshcat's server thread is
not known to be, so the command line draws a run with Meshcat in one process. ``processes=1``
draws in one process always.
"""

import os
import sys
import threading
from collections.abc import Callable, Mapping

from partial_servo.report.canvas import save_png


def _cpus():
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def can_fork():
    """Whether :func:`write_figures` may draw in a forked process here (the module's note)."""
    return sys.platform.startswith("linux") and hasattr(os, "fork") and _cpus() > 1 and threading.active_count() == 1


def _draw(make, path, suffix=""):
    """Make one figure and write it at ``path`` (through ``path + suffix`` and a rename)."""
    figure = make()
    if suffix:
        save_png(figure, path + suffix)
        os.replace(path + suffix, path)
    else:
        save_png(figure, path)


def _take(queue_fd, makers, paths, suffix=""):
    """Draw the figures whose indices this process reads from the queue, until it is empty."""
    while True:
        token = os.read(queue_fd, 1)
        if not token:
            return
        index = token[0]
        _draw(makers[index], paths[index], suffix)


def write_figures(makers: Mapping[str, Callable], out_dir: str, processes: int = 2) -> list:
    """Draw ``makers`` ({file stem: zero-argument callable returning a matplotlib ``Figure``})
    and write each as ``out_dir/<stem>.png``; return the paths, in the order of ``makers``.

    ``processes=2`` shares the figures with one forked process where :func:`can_fork`; else,
    and with ``processes=1``, they are drawn here one after another. The files are the same
    either way (each figure is made from the record alone)."""
    stems = list(makers)
    paths = [os.path.join(out_dir, f"{stem}.png") for stem in stems]
    calls = [makers[stem] for stem in stems]
    if processes < 2 or len(stems) < 2 or len(stems) > 255 or not can_fork():
        for make, path in zip(calls, paths):
            _draw(make, path)
        return paths
    for path in paths:  # a file left there by an earlier run would read as drawn by the child
        if os.path.exists(path):
            os.remove(path)
    read_fd, write_fd = os.pipe()
    try:
        os.write(write_fd, bytes(range(len(stems))))
    finally:
        os.close(write_fd)  # the queue is full: an empty read means no figure is left
    child = os.fork()
    if child == 0:  # the child: draw from the queue, then leave at once
        status = 1
        try:
            _take(read_fd, calls, paths, suffix=f".{os.getpid()}.part")
            status = 0
        finally:
            os._exit(status)
    try:
        _take(read_fd, calls, paths)
    finally:
        os.close(read_fd)
        os.waitpid(child, 0)
    for path in paths:  # what a child that failed mid-figure left
        if os.path.exists(f"{path}.{child}.part"):
            os.remove(f"{path}.{child}.part")
    for make, path in zip(calls, paths):
        if not os.path.exists(path):  # taken by a child that did not finish it
            _draw(make, path)
    return paths
