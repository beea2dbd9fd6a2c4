"""rcvsim's one input error, and what is not one.

InputError is the base of every error rcvsim raises for an input it cannot use: a scenario
file, a `--set`, a path recording, an OpenDRIVE file, a road or plant option, a plug-in, a
recording or video argument. str(error) is the user's line, `<where>: <field>: <problem>`,
naming the field, the place and what is allowed; the command line prints it as it is after
`error: ` and exits 2. A caller that knows more of the place (the scenario file's name, the
`--set` that put the field there) raises its own InputError with that prefix; no one edits the
text of a message. InputError is a ValueError, so code that catches ValueError (or one of the
classes below it, which keep their names) keeps catching it.

The mpc package has its own base, mpc.errors.MpcInputError, and InputError does not derive from
it, nor it from InputError: mpc imports nothing of rcvsim, and an rcvsim path or road error is
not the controller package's. Where both kinds can arrive (the command line) the code catches
INPUT_ERRORS, the two bases.

Not input errors, and so not InputErrors: rcvsim.util.files.OutputError (an output file could
not be written: the machine's problem, exit 1), rcvsim.studies.sweep.engines.EngineError (a
sweep engine or worker failed: exit 1, the finished rows kept), rcvsim.loop.plugin_load.
PluginFailure (a plug-in raised while it ran) and rcvsim.review.video.VideoUnavailable (this
machine cannot render). Each is an Exception (RuntimeError for VideoUnavailable) whose str is
one line; a ValueError handler does not catch them.
"""

from __future__ import annotations

from mpc.errors import MpcInputError


class InputError(ValueError):
    """An input rcvsim cannot use; str(error) is one line for the user."""


# The command line's "bad input" (exit 2): rcvsim's and the mpc package's.
INPUT_ERRORS = (InputError, MpcInputError)

__all__ = ["INPUT_ERRORS", "InputError"]
