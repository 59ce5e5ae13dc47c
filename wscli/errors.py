"""Errors the command line turns into one-line messages and exit codes."""

from __future__ import annotations

EXIT_NO_RESULT = 1  # unreachable pose, configuration that does not assemble, numerical failure
EXIT_BAD_INPUT = 2  # bad config file or command-line value
EXIT_INTERRUPTED = 130  # Ctrl-C (SIGINT): the shell's convention, 128 + 2


#: Characters of an input value a message may echo at most.
ECHO_LIMIT = 60


def clip(value, limit: int = ECHO_LIMIT) -> str:
    """repr(value) cut to ``limit`` characters with an ellipsis: a message names what it
    refuses without echoing all of it (an input may be megabytes)."""
    return cut(repr(value), limit)


def cut(text: str, limit: int = ECHO_LIMIT) -> str:
    """A text of the input (a field name, say) cut to ``limit`` characters with an ellipsis."""
    return text if len(text) <= limit else text[: limit - 1] + "\u2026"


class WscliError(Exception):
    """Base class: ``str(err)`` is the one line shown to the user."""

    exit_code = EXIT_NO_RESULT


class ConfigError(WscliError):
    """A design file that cannot be used: names the file, the dotted field and the problem."""

    exit_code = EXIT_BAD_INPUT

    def __init__(self, source: str, field: str, message: str):
        super().__init__(f"{source}: {field}: {message}")
        self.source = source
        self.field = field
        self.message = message


class UsageError(WscliError):
    """A command-line value that cannot be used."""

    exit_code = EXIT_BAD_INPUT
