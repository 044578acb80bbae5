"""The one exception type for bad user input.

``UserInputError`` (and its subclasses ``ConfigError``, ``AgentSpecError`` and the command
line's ``UsageError``) is raised where input is validated: a config file, an agent SPEC, a
scenario name, a command-line value. ``maglev-bench`` reports it as one line with exit code 2;
any other exception is a bug and keeps its traceback. It derives from ``ValueError`` so that
callers catching ``ValueError`` keep working.
"""

from __future__ import annotations

import reprlib


class UserInputError(ValueError):
    """Bad input from the user; the message names what was wrong and what is allowed."""


QUOTE_LIMIT = 200
"""The most characters of a value an error message quotes."""

_REPR = reprlib.Repr()
_REPR.maxstring = _REPR.maxother = QUOTE_LIMIT
_REPR.maxlist = _REPR.maxtuple = _REPR.maxdict = _REPR.maxset = 10
_REPR.maxlevel = 3


def quote(value: object) -> str:
    """``repr(value)`` for an error message, shortened to at most ``QUOTE_LIMIT`` characters
    (long strings and big or deep containers elided with ``...``)."""
    text = _REPR.repr(value)
    return text if len(text) <= QUOTE_LIMIT else text[:QUOTE_LIMIT - 3] + "..."
