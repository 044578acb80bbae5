"""The one exception type for bad user input.

``UserInputError`` (and its subclasses ``ConfigError``, ``AgentSpecError`` and the command
line's ``UsageError``) is raised where input is validated: a config file, an agent SPEC, a
scenario name, a command-line value. ``maglev-bench`` reports it as one line with exit code 2;
any other exception is a bug and keeps its traceback. It derives from ``ValueError`` so that
callers catching ``ValueError`` keep working.
"""

from __future__ import annotations


class UserInputError(ValueError):
    """Bad input from the user; the message names what was wrong and what is allowed."""
