"""``python -m wscli`` and the ``wscli`` console script.

The command line's own guard turns a Ctrl-C into "error: interrupted" and exit 130, but it only
exists once ``wscli.cli`` and the libraries behind it are loaded and typer has built the
commands from their signatures (a second or two). A Ctrl-C before that ends the same way here,
instead of as a traceback. While the libraries load, it ends the process from the signal handler,
before any library sees it: raised there as KeyboardInterrupt, it can be caught and turned into
that library's own error (pydantic, building its validators in Rust, reports it as a
SchemaError).

An interrupted run leaves by ``os._exit``: if the Ctrl-C landed while an extension module was
being initialised, CPython remembers it as unhandled and would end the process by SIGINT
(exit -2) after any normal exit, even one with code 130. Nothing is left to clean up by then:
the result folder is swapped atomically, or not at all.

Every other exit leaves the process's objects frozen out of the cyclic collector's reach
(:func:`_leave`): the interpreter's teardown collects while it clears the modules, each time
over every object, and took 0.5 to 0.8 s after a sweep; frozen, they are freed by their
reference counts alone, in about 0.1 s.
"""

import gc
import os
import signal
import sys

from wscli.errors import EXIT_INTERRUPTED


def _exit_interrupted() -> None:
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(EXIT_INTERRUPTED)


def _leave() -> None:
    """The command is done and the process ends: what lives is frozen (see the module note).
    An object in a reference cycle is then not collected at exit, which Python does not
    promise anyway; files are closed, and the atexit handlers run, as before."""
    gc.freeze()


def _interrupted_while_starting(*_) -> None:
    sys.stderr.write("error: interrupted (while starting; nothing was written)\n")
    _exit_interrupted()


def main() -> None:
    # A Ctrl-C while the libraries load ends the process from the handler (see the module note).
    # A Ctrl-C that the process was started to ignore (a background job) stays ignored.
    before = signal.getsignal(signal.SIGINT)
    if before is signal.default_int_handler:
        signal.signal(signal.SIGINT, _interrupted_while_starting)
    try:
        from wscli.cli import main as cli_main
    finally:  # (an import that fails is reported with Ctrl-C back as it was)
        signal.signal(signal.SIGINT, before)
    try:
        cli_main()
    except KeyboardInterrupt:  # before a command's guard: typer still building the commands
        _interrupted_while_starting()
    except SystemExit as exc:
        if exc.code == EXIT_INTERRUPTED:
            _exit_interrupted()
        _leave()
        raise
    _leave()


if __name__ == "__main__":
    main()
