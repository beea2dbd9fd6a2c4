"""A progress bar on a terminal; silent when stderr is not a TTY or when disabled (--quiet)."""

from __future__ import annotations

import sys
import time


class ProgressBar:
    def __init__(self, *, label: str, enabled: bool = True, stream=None, width: int = 30) -> None:
        self._stream = stream or sys.stderr
        self._enabled = enabled and hasattr(self._stream, "isatty") and self._stream.isatty()
        self._label = label
        self._width = width
        self._last_draw = 0.0
        self._drawn = False
        self._start = time.perf_counter()

    def update(self, fraction: float) -> None:
        if not self._enabled:
            return
        now = time.perf_counter()
        if now - self._last_draw < 0.1 and fraction < 1.0:
            return
        self._last_draw = now
        self._drawn = True
        filled = int(round(self._width * min(max(fraction, 0.0), 1.0)))
        bar = "#" * filled + "-" * (self._width - filled)
        self._stream.write(f"\r{self._label} [{bar}] {100 * fraction:5.1f}% {now - self._start:6.1f} s")
        self._stream.flush()

    def close(self) -> None:
        if self._enabled and self._drawn:
            self._stream.write("\n")
            self._stream.flush()
