"""The campaign's side of each Dask worker: its set-up (a Dask preload module), and the trial
processes that keep a worker's memory bounded however many trials it runs.

**Trial processes.** A process that builds one diagram per trial grows with every trial: drake
1.51.1 never frees a Python ``LeafSystem`` (Drake issue #22515), and this project's
``pipeline.build`` grows a process on 1.58.0 too (measured in docs/PERFORMANCE.md, "Campaign
memory").
The trials therefore run not in the worker process but in a child process of it, from a
:class:`concurrent.futures.ProcessPoolExecutor` that replaces each child after
``trials_per_process`` trials (``max_tasks_per_child``): what a child leaks is returned when it
is replaced, on every Drake, and the worker itself stays small. Dask runs a task in any executor
a worker has (``worker.executors``) by the task's annotation ``executor``:
:class:`TrialProcesses` is a ``WorkerPlugin`` that gives every worker, local or remote, present
or joining later, the executor :data:`TRIAL_EXECUTOR`, and the runner submits its trials
annotated with it.

- A child that dies (a segfault, the OOM killer) ends its worker at once, before the task's
  outcome reaches the scheduler, so Dask treats it as a lost worker: the trial is rescheduled
  (``distributed.scheduler.allowed-failures``, then ``KilledWorker``), as it was when trials ran
  in the worker.
- A worker started as a daemon process cannot have children (a remote ``dask worker`` without
  ``DASK_DISTRIBUTED__WORKER__DAEMON=False``): there the trials run in the worker's own thread
  pool, with a warning, and its memory is bounded only on a Drake that frees its diagrams.
- The children ignore SIGINT (Ctrl-C reaches the whole process group; the client handles it),
  and end themselves when their worker ends.
"""

import concurrent.futures
import logging
import multiprocessing
import os
import signal
import threading
import time

from distributed import WorkerPlugin

_logger = logging.getLogger(__name__)

# The name of the executor the trials run in, on every worker (the tasks' annotation).
TRIAL_EXECUTOR = "partial-servo-trials"
# Trials per child process: a child's growth against its start-up (docs/PERFORMANCE.md, "Campaign memory").
TRIALS_PER_PROCESS = 500
# The exit status of a worker whose trial process died.
TRIAL_PROCESS_DIED = 70
_ORPHAN_POLL_SECONDS = 0.5


def dask_setup(worker):
    """Dask preload of the local cluster's workers: ignore SIGINT (the client handles Ctrl-C:
    it cancels the tasks and closes the cluster, which stops the workers)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _child_setup(worker_pid):
    """Each trial process: no SIGINT, no per-look INFO lines, and an end with its worker."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    logging.getLogger("partial_servo").setLevel(logging.WARNING)
    threading.Thread(target=_exit_with_the_worker, args=(worker_pid,), name="exit-with-the-worker", daemon=True).start()


def _exit_with_the_worker(worker_pid):
    """A child of a ProcessPoolExecutor waits for its next task on a pipe it holds both ends of,
    so it outlives a worker that was killed or closed (Ctrl-C, the cluster's close): it ends
    itself within a second of becoming an orphan."""
    while os.getppid() == worker_pid:
        time.sleep(_ORPHAN_POLL_SECONDS)
    os._exit(0)


def _end_the_worker_if_the_child_died(future):
    if isinstance(future.exception(), concurrent.futures.process.BrokenProcessPool):
        os._exit(TRIAL_PROCESS_DIED)


def _default_malloc_for_children():
    """The trial processes start with glibc's own malloc trimming: a Nanny starts its worker with
    ``MALLOC_TRIM_THRESHOLD_=65536`` (Dask's ``distributed.nanny.pre-spawn-environ``, so that a
    worker's freed memory goes back to the system and its memory limit sees it), and a child
    inherits it; with it a run returns and refetches its memory from the kernel at every turn,
    about 8 % of a kinematic run here (docs/PERFORMANCE.md, "Campaigns that scale with their
    workers"). The children are bounded by their recycling instead. Only Dask's own value is
    removed (one a user set otherwise stays); its thread limits (OMP, MKL, OpenBLAS: 1) stay."""
    import dask

    dask_value = (dask.config.get("distributed.nanny.pre-spawn-environ", {}) or {}).get("MALLOC_TRIM_THRESHOLD_")
    if dask_value is not None and os.environ.get("MALLOC_TRIM_THRESHOLD_") == str(dask_value):
        del os.environ["MALLOC_TRIM_THRESHOLD_"]


class TrialProcessPool(concurrent.futures.ProcessPoolExecutor):
    """A ProcessPoolExecutor of spawned children, each replaced after ``trials_per_process``
    tasks; a child that dies ends this (worker) process, before the task's outcome is reported.
    """

    def __init__(self, workers, trials_per_process):
        super().__init__(
            max_workers=workers,
            max_tasks_per_child=trials_per_process,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=_child_setup,
            initargs=(os.getpid(),),
        )

    def submit(self, *args, **kwargs):
        future = super().submit(*args, **kwargs)
        # Registered before the caller's callbacks (asyncio's wrap_future), so it runs first.
        future.add_done_callback(_end_the_worker_if_the_child_died)
        return future


class TrialProcesses(WorkerPlugin):
    """Gives a worker the executor :data:`TRIAL_EXECUTOR`: a :class:`TrialProcessPool` with one
    child per worker thread, each child replaced after ``trials_per_process`` trials (the
    worker's own thread pool where the worker is a daemon process)."""

    name = "partial-servo-trial-processes"

    def __init__(self, trials_per_process=TRIALS_PER_PROCESS):
        if not (isinstance(trials_per_process, int) and trials_per_process >= 1):
            raise ValueError(f"trials_per_process must be a positive whole number; got {trials_per_process!r}")
        self.trials_per_process = trials_per_process
        self._pool = None

    def setup(self, worker):
        if multiprocessing.current_process().daemon:
            _logger.warning(
                "worker %s is a daemon process and cannot start trial processes: its trials run in "
                "the worker, whose memory then grows with Drake's leak (start it with "
                "DASK_DISTRIBUTED__WORKER__DAEMON=False)",
                worker.address,
            )
            worker.executors[TRIAL_EXECUTOR] = worker.executors["default"]
            return
        _default_malloc_for_children()
        self._pool = TrialProcessPool(worker.state.nthreads, self.trials_per_process)
        worker.executors[TRIAL_EXECUTOR] = self._pool

    def teardown(self, worker):
        worker.executors.pop(TRIAL_EXECUTOR, None)
        if self._pool is not None:
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._pool = None
