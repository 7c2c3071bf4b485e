"""flapfsi's test suite (pytest; ``make test`` runs it on every core with pytest-xdist)."""
import os

# One pytest-xdist worker per core, and the Python processes the tests start (CLI runs, sweep
# workers, examples): OpenBLAS's pool of a thread per core only competes with them, for about
# 0.1 CPU-s a process that imports numpy and 0.2 with scipy.linalg (the suite: 5 to 10 % less
# CPU, two runs each way). Set here, imported before the conftest and so before numpy, in the
# main process and every worker.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
