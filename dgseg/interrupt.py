"""Ctrl-C and SIGTERM: one place that turns a signal into a clean stop.

A signal handler records the signal and raises :class:`KeyboardInterrupt` (SIGINT) or
:class:`Terminated` (SIGTERM).  The exception can be swallowed where Python cannot propagate it
(a ``__del__`` or weakref callback prints "Exception ignored in ..." and goes on), so the record
stays: every loop of a run calls :func:`check` at its step boundary, which raises the pending
stop again.  :func:`deferred` holds both signals while a step is written, so no file is cut in
half.  Standard library only: it is imported before anything heavy.
"""

from __future__ import annotations

import signal
from collections.abc import Iterator
from contextlib import contextmanager

SIGNALS = (signal.SIGINT, signal.SIGTERM)

_pending: list[int] = []  # the signals received since install(), oldest first


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised like Ctrl-C so that outputs are finalized the same way."""


def _stop_for(signum: int) -> KeyboardInterrupt:
    return Terminated() if signum == signal.SIGTERM else KeyboardInterrupt()


def _handler(signum, frame) -> None:
    _pending.append(signum)
    raise _stop_for(signum)


def install() -> None:
    """Handle SIGINT and SIGTERM as described in the module docstring (main thread only)."""
    _pending.clear()
    for s in SIGNALS:
        signal.signal(s, _handler)


def pending() -> int | None:
    """The first signal received since :func:`install`, or None."""
    return _pending[0] if _pending else None


def check() -> None:
    """Raise the stop of a signal that arrived earlier (its first raise may have been lost)."""
    if _pending:
        raise _stop_for(_pending[0])


@contextmanager
def deferred() -> Iterator[None]:
    """Hold SIGINT/SIGTERM while the block runs (a write is never cut in half)."""
    try:
        old = signal.pthread_sigmask(signal.SIG_BLOCK, set(SIGNALS))
    except (AttributeError, ValueError):  # not the main thread / not POSIX
        yield
        return
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)
