"""Imported by the local pool's fork server before it forks any worker (rcvsim.util.workers.
WorkerPool): what a row runs, and the kernels a row loads (warm_up), so every worker has them at
the cost of a fork. An import that fails (a broken install) must not end the server: each row
reports it, as a worker on its own would."""

from rcvsim.studies.sweep.worker import import_row_modules, warm_up
from rcvsim.util.collector import long_lived

# What the imports made lives as long as the server and its forks: the garbage collector need not
# walk it while it is made, in a worker's collections, nor at the server's exit, which comes after
# the sweep's own (the server holds the sweep's stdout and stderr until then: 0.07 s less with it
# frozen). The warm-up comes after: its world is garbage once it has run, not frozen.
with long_lived():
    import_row_modules()
warm_up()
