"""Python's cyclic garbage collector around start-up work whose objects live until the process
ends (the imports, a built world, a fork server's preload).

While modules are imported the collector runs every 700 allocations and walks everything made so
far now and then (in `rcvsim run`, ~250 young and 2 full collections before the run: ~0.1 s, about
a tenth of its CPU) and finds next to nothing to free: module objects, functions and classes stay.
"""

from __future__ import annotations

import contextlib
import gc
from collections.abc import Iterator


@contextlib.contextmanager
def long_lived() -> Iterator[None]:
    """Within: the collector paused. Leaving normally: everything made so far frozen (gc.freeze:
    never walked again, in a later full collection nor at exit, nor copied by a fork's collector).
    The collector is then as it was before, also when the block raised (nothing frozen then)."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
        gc.freeze()
    finally:
        if enabled:
            gc.enable()
