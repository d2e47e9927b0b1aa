"""The ``pogo`` console script: signal handling first, then the command line.

Importing the CLI (typer, click, rich) takes a tenth of a second; a Ctrl-C
in that time would otherwise print a traceback, and a SIGTERM would end
pogo without a word. :mod:`pogo_cli.signals` imports only the standard
library, so its handler is in place before any of that.
"""

from __future__ import annotations

import sys

from pogo_cli import signals


def main() -> None:
    signals.install()
    try:
        signals.quiet_logged_stops()
        # The CLI (typer, click, rich) only once the handler is in place: a Ctrl-C while it is
        # imported is then reported in one line, not as a traceback.
        from pogo_cli.cli.main import main as cli_main
    except KeyboardInterrupt as stop:  # while the CLI itself was being imported
        signals.ignore()
        name = getattr(stop, "signal_name", "SIGINT")
        sys.stderr.write(f"pogo: interrupted ({name})\n")
        raise SystemExit(signals.EXIT_CODES[name]) from None
    cli_main()


if __name__ == "__main__":  # pragma: no cover
    main()
