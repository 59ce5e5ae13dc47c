"""``python -m wscli`` and the ``wscli`` console script.

The command line's own guard turns a Ctrl-C into "error: interrupted" and exit 130, but it only
exists once ``wscli.cli`` and the libraries behind it are loaded and typer has built the
commands from their signatures (a second or two). A Ctrl-C before that ends the same way here,
instead of as a traceback.

An interrupted run leaves by ``os._exit``: if the Ctrl-C landed while an extension module was
being initialised, CPython remembers it as unhandled and would end the process by SIGINT
(exit -2) after any normal exit, even one with code 130. Nothing is left to clean up by then:
the result folder is swapped atomically, or not at all.
"""

import os
import sys

from wscli.errors import EXIT_INTERRUPTED


def _exit_interrupted() -> None:
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(EXIT_INTERRUPTED)


def main() -> None:
    try:
        from wscli.cli import main as cli_main
    except KeyboardInterrupt:
        sys.stderr.write("error: interrupted (while starting; nothing was written)\n")
        _exit_interrupted()
    try:
        cli_main()
    except KeyboardInterrupt:  # before a command's guard: typer still building the commands
        sys.stderr.write("error: interrupted (while starting; nothing was written)\n")
        _exit_interrupted()
    except SystemExit as exc:
        if exc.code == EXIT_INTERRUPTED:
            _exit_interrupted()
        raise


if __name__ == "__main__":
    main()
