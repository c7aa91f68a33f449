"""Write a run's figures on two cores: a forked process draws some of them while this one draws
the rest; and :class:`FigureProcess`, a process that imports matplotlib while the command
simulates, then draws a kinematic run's figures from a plain-data view of its record.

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

import glob
import importlib
import os
import pickle
import signal
import sys
import threading
from collections.abc import Callable, Mapping

# matplotlib (partial_servo.report.canvas) is imported where a figure is drawn: a FigureProcess
# starts from a process that has not imported it.


def _cpus():
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def _os_threads():
    """The threads of this process, native ones included (Linux: /proc/self/task)."""
    try:
        return len(os.listdir("/proc/self/task"))
    except OSError:
        return threading.active_count()


def can_fork():
    """Whether :func:`write_figures` may draw in a forked process here (the module's note)."""
    return sys.platform.startswith("linux") and hasattr(os, "fork") and _cpus() > 1 and threading.active_count() == 1


def _draw(make, path, suffix=""):
    """Make one figure and write it at ``path`` (through ``path + suffix`` and a rename)."""
    from partial_servo.report.canvas import save_png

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


def write_figures(makers: Mapping[str, Callable], out_dir: str, processes: int = 2, atomic: bool = False) -> list:
    """Draw ``makers`` ({file stem: zero-argument callable returning a matplotlib ``Figure``})
    and write each as ``out_dir/<stem>.png``; return the paths, in the order of ``makers``.

    ``processes=2`` shares the figures with one forked process where :func:`can_fork`; else,
    and with ``processes=1``, they are drawn here one after another. The files are the same
    either way (each figure is made from the record alone). ``atomic``: this process, too,
    writes each file under a temporary name (``<stem>.png.<pid>.part``) and renames it, so that
    a file that exists is whole (a :class:`FigureProcess` draws so)."""
    stems = list(makers)
    paths = [os.path.join(out_dir, f"{stem}.png") for stem in stems]
    calls = [makers[stem] for stem in stems]
    own_suffix = f".{os.getpid()}.part" if atomic else ""
    if processes < 2 or len(stems) < 2 or len(stems) > 255 or not can_fork():
        for make, path in zip(calls, paths):
            _draw(make, path, own_suffix)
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
        _take(read_fd, calls, paths, own_suffix)
    finally:
        os.close(read_fd)
        os.waitpid(child, 0)
    for path in paths:  # what a child that failed mid-figure left
        if os.path.exists(f"{path}.{child}.part"):
            os.remove(f"{path}.{child}.part")
    for make, path in zip(calls, paths):
        if not os.path.exists(path):  # taken by a child that did not finish it
            _draw(make, path, own_suffix)
    return paths


# The figure hooks (a TaskKind's ``figures``) that a FigureProcess draws, each with the
# "module:function" that turns a record into the picklable data the hook draws from.
FIGURE_VIEWS = {"partial_servo.report.plotting:run_figure_makers": "partial_servo.report.figure_view:figure_view"}


def _resolve(name):
    module, _, attribute = name.partition(":")
    return getattr(importlib.import_module(module), attribute)


def _read_all(fd):
    chunks = []
    while True:
        chunk = os.read(fd, 1 << 16)
        if not chunk:
            return b"".join(chunks)
        chunks.append(chunk)


def _write_all(fd, data):
    view = memoryview(data)
    while view:
        view = view[os.write(fd, view) :]


def _serve(job_fd, result_fd, modules):
    """The figure process: import ``modules``, read one job (``(hook, data, out_dir)``, pickled)
    from ``job_fd`` until it closes, send the stems of the hook's figures on ``result_fd``, draw
    them with :func:`write_figures` (two processes, every file through a rename) and leave with
    0; with 1 on any error (the caller draws what is missing, and an error is raised there). An
    empty job (the caller closed the pipe) ends it with 0."""
    status = 1
    try:
        os.setpgid(0, 0)  # its own group: the caller stops it and its helper together
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # an interrupt is the caller's to report
        # No terminal: a background group that writes to one may be stopped (stty tostop); the
        # caller redraws, and so reports, whatever fails here.
        devnull = os.open(os.devnull, os.O_RDWR)
        for fd in (0, 1, 2):
            os.dup2(devnull, fd)
        if devnull > 2:
            os.close(devnull)
        for name in modules:
            importlib.import_module(name)
        payload = _read_all(job_fd)
        os.close(job_fd)
        if payload:
            hook, data, out_dir = pickle.loads(payload)
            makers = _resolve(hook)(data)
            _write_all(result_fd, "\n".join(makers).encode())
            os.close(result_fd)
            write_figures(makers, out_dir, atomic=True)
        status = 0
    finally:
        os._exit(status)


class FigureProcess:
    """A process forked at the start of a command, before the simulation's imports, that
    imports matplotlib and the figure modules while this process simulates; then draws the
    run's figures from a plain-data view of its record, on two cores (:func:`write_figures`).

    A kinematic ``simulate`` spends more time importing matplotlib (about 0.45 s on the 2-core
    machine of docs/PERFORMANCE.md) than importing pydrake and the package and simulating
    (about 0.45 s); the two now overlap. Only the hooks of :data:`FIGURE_VIEWS` are drawn so:
    the view of the record (:func:`partial_servo.report.figure_view.figure_view`) pickles
    without pydrake, so the process imports nothing else. The files are the same as drawn in
    this process (tests/test_figures.py).

    Safety: it is forked only where :func:`can_fork` (Linux, more than one CPU, no other Python
    thread) and this process has no native thread either (a command's start, before numpy and
    pydrake: CPython's own criterion for a safe fork), in its own process group and deaf to
    SIGINT (the command reports an interrupt, and :meth:`close` stops the process and its
    helper). Every file it writes appears whole (a rename); :meth:`draw` returns None where it
    did not write them all, and the caller then draws them itself (an error in a figure is
    raised there, as without this process).

    Use::

        figures = FigureProcess.start()  # None where can_fork() is false
        try:
            ...  # import, simulate
            paths = figures.draw(hook, record, out_dir) if figures and figures.draws(hook) else None
        finally:
            if figures:
                figures.close()
    """

    MODULES = ("partial_servo.report.plotting",)

    def __init__(self, pid, job_fd, result_fd):
        self.pid, self._job, self._result = pid, job_fd, result_fd

    @classmethod
    def start(cls, modules=MODULES):
        """Fork the figure process (it imports ``modules``); None where :func:`can_fork` is false
        or this process runs a thread of any kind (a native one too: numpy's OpenBLAS pool,
        Drake's renderer), as at a command's start, before those imports."""
        if not can_fork() or _os_threads() != 1:
            return None
        job_read, job_write = os.pipe()
        result_read, result_write = os.pipe()
        pid = os.fork()
        if pid == 0:
            os.close(job_write)
            os.close(result_read)
            _serve(job_read, result_write, modules)
        os.close(job_read)
        os.close(result_write)
        try:
            os.setpgid(pid, pid)  # as the process does itself: whichever comes first
        except OSError:
            pass
        return cls(pid, job_write, result_read)

    @staticmethod
    def draws(hook):
        """Whether a FigureProcess can draw the figures of the TaskKind ``figures`` hook ``hook``."""
        return hook in FIGURE_VIEWS

    def draw(self, hook, record, out_dir):
        """Have the process draw ``hook``'s figures of ``record`` into ``out_dir``; wait for it.
        Returns the paths written, in the hook's order, or None where the process did not write
        them all (it failed, or the record did not pickle): then draw them in this process."""
        if self.pid is None:
            return None
        try:
            try:
                data = _resolve(FIGURE_VIEWS[hook])(record)
                _write_all(self._job, pickle.dumps((hook, data, out_dir), protocol=pickle.HIGHEST_PROTOCOL))
            except Exception:  # a process that died, or a record that does not pickle: drawn here
                pass
            finally:
                os.close(self._job)
                self._job = None
            stems = [stem for stem in _read_all(self._result).decode().split("\n") if stem]
            os.close(self._result)
            self._result = None
            _, status = os.waitpid(self.pid, 0)
            self.pid = None
        except BaseException:  # an interrupt: stop it before the caller removes its folder
            self.close()
            raise
        for leftover in glob.glob(os.path.join(glob.escape(out_dir), "*.png.*.part")):
            os.remove(leftover)
        paths = [os.path.join(out_dir, f"{stem}.png") for stem in stems]
        if status != 0 or not paths or not all(os.path.exists(path) for path in paths):
            return None
        return paths

    def close(self):
        """Stop the process and its helper if they still run (no job sent, or an interrupt)."""
        for fd in (self._job, self._result):
            if fd is not None:
                os.close(fd)
        self._job = self._result = None
        if self.pid is not None:
            try:
                os.killpg(self.pid, signal.SIGKILL)
            except OSError:  # not yet in its own group: the process alone
                os.kill(self.pid, signal.SIGKILL)
            os.waitpid(self.pid, 0)
            self.pid = None
