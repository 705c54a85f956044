"""Preload of the Dask worker processes of :class:`sim.batch.engine.Engine` (``LocalCluster(preload=
["sim.runtime.dask_worker"])``): imported in each worker process's main thread when its worker starts.

A terminal's Ctrl-C goes to the whole process group, the workers included; each then stopped
with a KeyboardInterrupt traceback from its event loop. The workers start with SIGINT blocked
(the engine starts them inside :func:`sim.runtime.shutdown.workers_start_deaf`) and here ignore it, which
also drops one that came while they were importing: the main process takes the Ctrl-C and
closes the cluster, which ends them.
"""

from __future__ import annotations

import signal
import threading

if threading.current_thread() is threading.main_thread():
    signal.signal(signal.SIGINT, signal.SIG_IGN)
