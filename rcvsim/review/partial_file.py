"""An output a recorder writes during a run under a hidden partial name and, once, either
publishes whole at the run's end or removes when the run failed: the Rerun recording and the
video share this life cycle."""

from __future__ import annotations

from pathlib import Path as FilePath

from rcvsim.util.files import publish


class PartialFile:
    """The partial file of one output and its end, which comes once: finish or abort."""

    def __init__(self, *, path: FilePath | None, partial: FilePath | None) -> None:
        self.path = path
        self.partial = partial
        self.ended = False

    def end_finish(self, *, error: type[Exception]) -> None:
        """Mark the output finished; `error` ("finish: already called") if it had ended."""
        if self.ended:
            raise error("finish: already called")
        self.ended = True

    def end_abort(self) -> bool:
        """Mark the output aborted; False (nothing to do) if it had ended already."""
        if self.ended:
            return False
        self.ended = True
        return True

    def publish(self) -> FilePath | None:
        """Move the complete partial file to its path (rcvsim.util.files.publish); the path."""
        if self.partial is not None and self.path is not None:
            publish(self.partial, self.path)
        return self.path

    def discard(self) -> None:
        """Remove the partial file, if one was written."""
        if self.partial is not None and self.partial.exists():
            self.partial.unlink()
