"""Error types a user can act on.

Every error that comes from user input (a config key, a CLI argument, an env id, a missing or
corrupted artifact) is a :class:`SynthError`. The CLI prints its message on one line and exits
with status 2; it never shows a traceback for these.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable


class SynthError(Exception):
    """Base class for errors caused by input the user can fix."""


class ConfigError(SynthError, ValueError):
    """A pipeline, stage config or ``--set`` override is invalid."""


class ArtifactError(SynthError):
    """An artifact is missing, unreadable or fails its integrity check."""


class StageError(SynthError):
    """A stage cannot run with what it was given (missing input, unknown stage, ...)."""


class GraphError(SynthError, ValueError):
    """A policy graph is malformed or was executed against its rules."""


def did_you_mean(name: str, choices: Iterable[str]) -> str:
    """Return a ``" Did you mean: `x`?"`` suffix for the closest choice, or ``""``.

    >>> did_you_mean("horizn", ["horizon", "seed"])
    ' Did you mean: `horizon`?'
    """
    close = difflib.get_close_matches(name, list(choices), n=1, cutoff=0.6)
    return f" Did you mean: `{close[0]}`?" if close else ""
