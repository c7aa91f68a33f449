"""Set-up of each Dask worker process of a local campaign cluster (a Dask preload module).

Ctrl-C in a terminal reaches the whole process group: the workers too, which would each print
a KeyboardInterrupt traceback. The client handles the interrupt (it cancels the tasks and
closes the cluster, which stops the workers), so the workers ignore SIGINT.
"""

import signal


def dask_setup(worker):
    signal.signal(signal.SIGINT, signal.SIG_IGN)
