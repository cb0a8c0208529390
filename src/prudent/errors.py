"""Errors raised on bad user input. Each message names the problem and the valid choices."""

from __future__ import annotations

import difflib
import re
from collections.abc import Iterable


class PrudentError(Exception):
    """Base class of the errors Prudent raises with a message for the user (the CLI prints it as
    one `error:` line and exits with `exit_code`: 2 for bad input, 1 for a run that failed)."""

    exit_code = 2


class ConfigError(PrudentError, ValueError):
    """An unknown config key, a value of the wrong type, or an invalid value."""


class UnknownIdError(PrudentError, KeyError):
    """An unknown algorithm, environment or experiment id."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0])


class CheckpointError(PrudentError):
    """A run directory whose checkpoints or progress cannot be continued from."""


class NonFiniteError(PrudentError, ArithmeticError):
    """A NaN or inf where a run needs finite numbers: an env's transition, a model's weights,
    predictions or fit loss. The run stops; what it logged before stays."""

    exit_code = 1


def choices_message(kind: str, name: str, valid: Iterable[str], suggest: Iterable[str] = ()) -> str:
    """`unknown env 'Foo' (did you mean 'Bar'?); valid choices: a, b, c`. The hint is `suggest`
    where given, else the valid ids of which `name` is the id without its version (`Foo` of
    `Foo-v0`, `Foo-v1`), else the closest valid choice."""
    valid = sorted(valid)
    versions = [v for v in valid if re.fullmatch(re.escape(name) + r"-v\d+", v)]
    close = list(suggest) or versions or difflib.get_close_matches(name, valid, n=1)
    hint = f" (did you mean {' or '.join(repr(c) for c in close)}?)" if close else ""
    return f"unknown {kind} '{name}'{hint}; valid choices: {', '.join(valid)}"
