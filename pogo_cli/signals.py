"""Ctrl-C and SIGTERM: at any moment, one line on stderr and exit 130 or 143.

The handler records the signal first and raises :class:`Stop` (a
KeyboardInterrupt) second. Python runs a signal handler between bytecodes
of the main thread, which may be inside a weakref, GC or ``__del__``
callback; an exception raised there is "ignored" (printed as "Exception
ignored in ...") and the program goes on as if nothing happened. That is
how a Ctrl-C could be lost. So:

- :func:`install` also hooks ``sys.unraisablehook``: a swallowed Stop prints
  nothing and is raised again 5 ms later from a SIGALRM timer, outside the
  callback (and again, should that land in a callback too);
- the main loops call :func:`check` at their safe points (after each seed,
  before reporting success), which raises the recorded signal even if every
  raise was swallowed;
- a library that logs the Stop before passing it on (SQLAlchemy's pool logs
  "Exception closing connection" with the traceback when a Ctrl-C lands
  while it closes a connection, then re-raises) prints nothing: its log
  records about a Stop, and all of them once a signal has come, are dropped;
  every other record is printed as before;
- the console script leaves with ``os._exit`` once a command is done
  (pogo_cli.cli.main.main), so a signal during interpreter finalisation, after
  Python has restored the default handlers, cannot end pogo without a word.

This module is imported before anything heavy (``pogo_cli.entry``), so the
handler is in place from the first milliseconds of the process. It imports
nothing beyond the standard library.
"""

from __future__ import annotations

import signal
import sys

#: Exit code per signal (128 + the signal's number, as a shell reports it).
EXIT_CODES = {"SIGINT": 130, "SIGTERM": 143}

_received: str | None = None
_previous_unraisable_hook = None


class Stop(KeyboardInterrupt):
    """The user stopped pogo; ``signal_name`` says how (SIGINT or SIGTERM)."""

    def __init__(self, signal_name: str):
        super().__init__(signal_name)
        self.signal_name = signal_name


def _handler(signum, _frame) -> None:
    global _received
    if _received is not None:
        # A second Ctrl-C while the first Stop unwinds or is being reported:
        # raising again could escape an except clause as a traceback.
        return
    _received = signal.Signals(signum).name  # the first signal decides the exit code
    raise Stop(_received)


def _redeliver(_signum, _frame) -> None:
    raise Stop(_received or "SIGINT")


#: Delay before a swallowed Stop is raised again (s).
REDELIVERY_S = 0.005


def _unraisable(unraisable) -> None:
    if isinstance(unraisable.exc_value, KeyboardInterrupt) and _received is not None:
        # Our Stop, raised inside a callback that cannot propagate it. Say
        # nothing, and raise it again shortly, from a timer: a signal sent now
        # (raise_signal, os.kill, even starting a thread) would run a handler
        # at once, inside this hook, where it would be lost again.
        try:
            signal.signal(signal.SIGALRM, _redeliver)
            signal.setitimer(signal.ITIMER_REAL, REDELIVERY_S)
        except ValueError:  # not the main thread: check() at the next safe point stops pogo
            pass
        return
    (_previous_unraisable_hook or sys.__unraisablehook__)(unraisable)


#: Loggers of libraries that log an exception (with its traceback) before re-raising it.
RERAISING_LOGGERS = ("sqlalchemy",)


def _not_a_stop(record) -> bool:
    """A logging filter: False for a record about a Stop, or logged once a signal has come (the
    interrupt is reported by pogo). After a Ctrl-C the pool's clean-up of the connection it
    interrupted can fail in turn (a closed or half-closed connection), and SQLAlchemy logs that
    failure, not the Stop, with a traceback."""
    if _received is not None:
        return False
    return not (record.exc_info and isinstance(record.exc_info[1], KeyboardInterrupt))


def quiet_logged_stops() -> None:
    """Give each of RERAISING_LOGGERS the handler Python's last resort would be (stderr, WARNING
    and above, the bare message), minus the records about a Stop. Idempotent. Called by the
    entry point after :func:`install`, where a Stop during the import of logging is reported."""
    # logging only here, after install(): this module is imported before any handler is in
    # place, and a Ctrl-C while logging is imported must be reported in one line.
    import logging

    for name in RERAISING_LOGGERS:
        logger = logging.getLogger(name)
        if any(getattr(h, "_pogo_stop_filter", False) for h in logger.handlers):
            continue
        handler = logging.StreamHandler()  # sys.stderr at each write, as the last resort
        handler.setLevel(logging.WARNING)
        handler.addFilter(_not_a_stop)
        handler._pogo_stop_filter = True
        logger.addHandler(handler)


def install() -> None:
    """Handle SIGINT and SIGTERM with the recording handler (main thread only; idempotent)."""
    global _previous_unraisable_hook
    for name in EXIT_CODES:
        signal.signal(getattr(signal, name), _handler)
    if sys.unraisablehook is not _unraisable:
        _previous_unraisable_hook = sys.unraisablehook
        sys.unraisablehook = _unraisable


def ignore() -> None:
    """Ignore further signals (while pogo reports an interrupt: a second Ctrl-C must not cut it short)."""
    for name in EXIT_CODES:
        signal.signal(getattr(signal, name), signal.SIG_IGN)


def received() -> str | None:
    """The name of the first signal received since :func:`reset`, or None."""
    return _received


def check() -> None:
    """Raise :class:`Stop` if a signal has been received (a safe point of a main loop)."""
    if _received is not None:
        raise Stop(_received)


def reset() -> None:
    """Forget a received signal (tests run many commands in one process)."""
    global _received
    _received = None
