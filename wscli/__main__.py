"""``python -m wscli`` and the ``wscli`` console script.

The command line's own guard turns a Ctrl-C into "error: interrupted" and exit 130, but it only
exists once ``wscli.cli`` and the libraries behind it are loaded (a second or two). A Ctrl-C
during that load ends the same way here, instead of as a traceback.
"""

import sys

from wscli.errors import EXIT_INTERRUPTED


def main() -> None:
    try:
        from wscli.cli import main as cli_main
    except KeyboardInterrupt:
        sys.stderr.write("error: interrupted (while starting; nothing was written)\n")
        raise SystemExit(EXIT_INTERRUPTED) from None
    cli_main()


if __name__ == "__main__":
    main()
