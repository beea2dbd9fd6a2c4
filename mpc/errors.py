"""The mpc package's one input error.

Every error the package raises for an input it cannot use (a controller configuration, a
parameter file, a reference path, a weight schedule, a solver name, a YAML text) is an
MpcInputError: str(error) is one line for the user, `<field>: <problem>`, naming the field and
what is allowed, so a caller shows it as it is (or raises its own error with the same line). It
is a ValueError, so code that catches ValueError keeps catching it.

mpc imports nothing of rcvsim; rcvsim's own input error (rcvsim.util.errors.InputError) is a
sibling, not a subclass, and the command line catches both.
"""

from __future__ import annotations


class MpcInputError(ValueError):
    """An input the mpc package cannot use; str(error) is one line for the user."""


__all__ = ["MpcInputError"]
