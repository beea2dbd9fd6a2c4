"""Imported by the figure pool's fork server (rcvsim.review.run_figures.PRELOAD) before it forks
a worker: matplotlib and the run's figure writers, once, while `rcvsim run` goes on with its own
imports and its run. An import that fails (a broken install) must not end the server: the
figures then fail to draw in the workers, each a note, as they would in the command."""

from rcvsim.review.run_figures import import_figure_modules
from rcvsim.util.collector import long_lived
from rcvsim.util.workers import end_without_teardown

# What the imports made lives as long as the server and its forks: the collector need not walk it
# while it is made nor in a worker's collections.
with long_lived():
    try:
        import_figure_modules()
    except Exception:  # noqa: BLE001 - each job then says so (rcvsim.review.run_figures.draw)
        pass
end_without_teardown()     # at its exit: no teardown, it holds the caller's stdout and stderr
