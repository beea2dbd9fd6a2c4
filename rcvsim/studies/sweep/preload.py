"""Imported by the local pool's fork server before it forks any worker (rcvsim.util.workers.
WorkerPool): what a row runs, and the kernels a row loads (warm_up), so every worker has them at
the cost of a fork. An import that fails (a broken install) must not end the server: each row
reports it, as a worker on its own would."""

import gc

from rcvsim.studies.sweep.worker import import_row_modules, warm_up
from rcvsim.util.collector import long_lived
from rcvsim.util.workers import end_without_teardown

# What the imports and the warm-up made lives as long as the server and its forks: the garbage
# collector need not walk it while it is made, in a worker's collections, nor at the server's
# exit, which comes after the sweep's own (the server holds the sweep's stdout and stderr until
# then: with the warm-up's kernels not frozen its exit took 0.10-0.12 s, frozen 0.05 s). The
# warm-up's world is garbage once it has run: collected before the rest is frozen, by a collection
# that walks only what the warm-up made (the imports are frozen first: walking them too took
# 0.065 s of the server's start, on every sweep's critical path, against 0.035 s).
with long_lived():
    import_row_modules()
    gc.freeze()
    warm_up()
    gc.collect()
end_without_teardown()     # at its exit: no teardown, it holds the caller's stdout and stderr
