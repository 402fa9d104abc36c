"""Ctrl-C and SIGTERM: one place that turns a signal into a clean stop.

A handler records the signal and raises :class:`KeyboardInterrupt` (SIGINT) or
:class:`Terminated` (SIGTERM) in the main thread.  Python cannot always propagate that
exception, so four more layers make sure a stop is never lost:

1. a stop raised inside a weakref callback, ``__del__`` or other place whose exceptions Python
   prints as "Exception ignored in ..." and drops is delivered again at once (the message is
   not printed: the stop is not an error);
2. every loop of a run calls :func:`check` at its step boundary, which raises a recorded stop
   again (for one caught by a library, e.g. numba's compiler turning it into its own error);
3. :func:`stop_for_pending` tells the command that an exception raised after a signal arrived
   is that stop, whatever its type;
4. a watchdog thread, started by the first signal, ends the process ``grace`` seconds later if
   it is still running (a phase that neither returns to Python nor reaches a :func:`check`).
   It waits for the write in progress (see :func:`deferred`), prints one line and exits with
   128 + the signal number, so no file is cut in half.

:func:`deferred` holds the stop back while a step is written: the handler only records it and
the block raises it when it ends.  This works whichever thread the kernel delivers the signal
to (numba and dask start threads), which a signal mask in the main thread alone would not.

A second signal while a stop is under way only records itself: raising again would break the
clean-up of the first (the final summary), and the watchdog bounds the time anyway.

Before :func:`install` (the imports of the interpreter and of ``dgseg``) the command may
:func:`hold` both signals; :func:`install` releases them, so a signal sent during start-up is
handled like any other instead of printing a traceback from the middle of an import.

Standard library only: it is imported before anything heavy.
"""

from __future__ import annotations

import _thread
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager

SIGNALS = (signal.SIGINT, signal.SIGTERM)
GRACE = 2.0  # seconds the watchdog gives a stop to end the process by itself
WRITE_WAIT = 30.0  # seconds the watchdog waits for a write in progress

_pending: list[int] = []  # the signals received since install(), oldest first


class _State:
    generation = 0  # bumped by install() and its restore: an old watchdog then does nothing
    lost = False  # a stop was dropped (see _unraisable): the watchdog has it delivered again
    redeliver = False  # the watchdog asks the handler to raise the stop again
    hold = 0  # depth of deferred() blocks in the main thread
    held = False  # a stop arrived inside deferred(): raise it when the block ends
    writes = 0  # deferred() blocks running in any thread
    finished = False  # the command has reported its end: the watchdog must not
    closing = False  # the watchdog is ending the process: no write may start
    message: Callable[[int, bool], str] | None = None
    grace = GRACE
    unraisablehook = sys.unraisablehook  # the one install() replaced


_cond = threading.Condition()  # guards _State.writes and the end of the process
_main_ident = threading.main_thread().ident


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised like Ctrl-C so that outputs are finalized the same way."""


def _stop_for(signum: int) -> KeyboardInterrupt:
    return Terminated() if signum == signal.SIGTERM else KeyboardInterrupt()


def exit_code(signum: int) -> int:
    """The shell's exit status for a process stopped by ``signum``: 130 (SIGINT), 143 (SIGTERM)."""
    return 128 + int(signum)


def _handler(signum, frame) -> None:
    if _State.redeliver:  # the first stop was dropped (see _unraisable): raise it again
        _State.redeliver = False
    else:
        _pending.append(signum)
        if len(_pending) > 1:
            return  # a stop is under way already
        _start_watchdog()
    if _State.hold:
        _State.held = True
        return
    _State.held = False
    raise _stop_for(_pending[0])


def _unraisable(unraisable) -> None:
    """A stop raised where Python drops exceptions: have it delivered again, silently.

    Not from here: a handler run inside this hook would be dropped too.  The watchdog thread
    asks for the new delivery, which the main thread then gets outside this context.
    """
    if isinstance(unraisable.exc_value, KeyboardInterrupt) and _pending:
        with _cond:
            _State.lost = True
            _cond.notify_all()
        return
    _State.unraisablehook(unraisable)


def hold() -> None:
    """Block SIGINT and SIGTERM until :func:`install` (start-up of the command only)."""
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_BLOCK, set(SIGNALS))


def install(
    message: Callable[[int, bool], str] | None = None, grace: float = GRACE
) -> Callable[[], None]:
    """Handle SIGINT and SIGTERM as described in the module docstring (main thread only).

    ``message(signum, True)`` is the line the watchdog prints when it ends the process.  Both
    signals are handled even if they were ignored when the process started (a background job
    of a shell script inherits SIGINT ignored): ``kill -INT`` stops a run however it was
    started.  Signals blocked by :func:`hold` (or by the parent) are released, so one that
    arrived during start-up is handled now.  Returns a function that restores the previous
    handlers and stops the watchdog (for a command run inside a longer-lived process).
    """
    _pending.clear()
    _State.generation += 1
    _State.redeliver = _State.lost = _State.held = _State.finished = _State.closing = False
    _State.hold = 0
    _State.message = message
    _State.grace = grace
    old = {s: signal.getsignal(s) for s in SIGNALS}
    for s in SIGNALS:
        signal.signal(s, _handler)
    old_hook = _State.unraisablehook = sys.unraisablehook
    sys.unraisablehook = _unraisable
    if hasattr(signal, "pthread_sigmask"):
        try:
            signal.pthread_sigmask(signal.SIG_UNBLOCK, set(SIGNALS))
        except KeyboardInterrupt:
            pass  # a signal held during start-up: recorded, and raised by the caller's check()

    def restore() -> None:
        finish()
        with _cond:
            _State.generation += 1
        _pending.clear()  # the stop was reported: a later run in this process starts afresh
        sys.unraisablehook = old_hook
        for s, h in old.items():
            signal.signal(s, h)

    return restore


def pending() -> int | None:
    """The first signal received since :func:`install`, or None."""
    return _pending[0] if _pending else None


def stop() -> KeyboardInterrupt:
    """The exception for the pending signal (SIGINT if none): ``raise interrupt.stop() from e``."""
    return _stop_for(_pending[0] if _pending else signal.SIGINT)


def check() -> None:
    """Raise the stop of a signal that arrived earlier (its first raise may have been lost)."""
    if _pending:
        raise _stop_for(_pending[0])


def stop_for_pending(exc: BaseException) -> int | None:
    """The signal that ``exc`` stands for: the pending one, or SIGINT/SIGTERM for a stop raised
    without a signal (``KeyboardInterrupt``/``Terminated`` from Python code); None otherwise."""
    if _pending:
        return _pending[0]
    if isinstance(exc, Terminated):
        return signal.SIGTERM
    if isinstance(exc, KeyboardInterrupt):
        return signal.SIGINT
    return None


def finish() -> None:
    """The command is about to report its end: from now on the watchdog does nothing.

    If the watchdog is ending the process already, this waits for it (one line, not two)."""
    with _cond:
        _State.finished = True
        _cond.notify_all()


@contextmanager
def deferred() -> Iterator[None]:
    """Hold a stop back while the block runs (a write is never cut in half); raise it after.

    Also for the heavy imports of the command: a stop raised inside a compiled module's
    initialisation leaves the module half made (and may be dropped by it).
    """
    main = threading.get_ident() == _main_ident
    if main:
        _State.hold += 1
    try:
        with _cond:
            while _State.closing:  # the process is about to end: do not start a write
                _cond.wait()
            _State.writes += 1
        try:
            yield
        finally:
            with _cond:
                _State.writes -= 1
                _cond.notify_all()
    finally:
        if main:
            _State.hold -= 1
    if main and not _State.hold and _State.held:
        _State.held = False
        check()


def _start_watchdog() -> None:
    gen = _State.generation
    threading.Thread(target=_watchdog, args=(gen,), name="dgseg-watchdog", daemon=True).start()


def _watchdog(gen: int) -> None:
    """Deliver a dropped stop again; end the process ``grace`` s after the first signal."""
    deadline = time.monotonic() + _State.grace
    with _cond:
        while True:
            if _State.generation != gen or _State.finished:
                return
            if _State.lost:
                _State.lost = False
                _State.redeliver = True
                _thread.interrupt_main(_pending[0])  # _handler runs again in the main thread
            left = deadline - time.monotonic()
            if left <= 0.0:
                break
            _cond.wait(left)
        _State.closing = True  # no write starts from now on; wait for the one in progress
        _cond.wait_for(lambda: _State.writes == 0, WRITE_WAIT)
        if _State.generation != gen or _State.finished:
            _State.closing = False
            _cond.notify_all()
            return
        signum = _pending[0]
        line = _State.message(signum, True) if _State.message else f"stopped by signal {signum}"
        try:
            os.write(2, (line + "\n").encode())  # not sys.stderr: the main thread may hold it
        except OSError:
            pass
        os._exit(exit_code(signum))
