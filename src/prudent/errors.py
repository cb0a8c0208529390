"""Errors raised on bad user input. Each message names the problem and the valid choices."""

from __future__ import annotations

import difflib
from collections.abc import Iterable


class PrudentError(Exception):
    """Base class of the errors Prudent raises on bad input."""


class ConfigError(PrudentError, ValueError):
    """An unknown config key, a value of the wrong type, or an invalid value."""


class UnknownIdError(PrudentError, KeyError):
    """An unknown algorithm, environment or experiment id."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0])


def choices_message(kind: str, name: str, valid: Iterable[str]) -> str:
    """`unknown env 'Foo' (did you mean 'Bar'?); valid choices: a, b, c`."""
    valid = sorted(valid)
    close = difflib.get_close_matches(name, valid, n=1)
    hint = f" (did you mean '{close[0]}'?)" if close else ""
    return f"unknown {kind} '{name}'{hint}; valid choices: {', '.join(valid)}"
