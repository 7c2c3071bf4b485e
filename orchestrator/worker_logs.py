"""Preloaded into every worker of a sweep's local cluster (``distributed.worker.preload``).

A worker whose heartbeat is on the wire while the cluster shuts down (a finished sweep, Ctrl-C, a
closed terminal) logs "Failed to communicate with scheduler during heartbeat" with a traceback:
a known race of dask.distributed's shutdown (dask/distributed#7891), which failed a Ctrl-C test
here once. The sweep's own process stops the cluster and says what happened,
so that message alone is dropped; every other worker log passes as before.
"""
from __future__ import annotations

import logging

HEARTBEAT_RACE = "Failed to communicate with scheduler during heartbeat"


class WithoutHeartbeatRace(logging.Filter):
    def filter(self, record: logging.LogRecord) -> bool:
        return not str(record.msg).startswith(HEARTBEAT_RACE)


def dask_setup(worker) -> None:
    """Called by dask in each worker process as it starts (restarted workers too)."""
    logging.getLogger("distributed.worker").addFilter(WithoutHeartbeatRace())
