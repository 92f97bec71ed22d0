"""SIGINT and SIGTERM that no library can swallow or mangle.

A signal that arrives while CasADi or IPOPT runs reaches Python through the
library's own interrupt check, which may turn the ``KeyboardInterrupt`` into a
``SystemError``/``RuntimeError`` or into a normal return with a "user requested
stop" status. So the handler installed by :func:`install` records the signal
before it raises: :func:`check` (called after every solver call) raises it again
where the library swallowed it, and :func:`converting` turns whatever exception
escapes while a signal is pending into :class:`Interrupted`, which commands
catch (it is a ``KeyboardInterrupt``) to save what they computed.

:func:`shielded` defers the raise while a file is written (the signal is still
recorded and raised when the write is done), so a second Ctrl-C cannot cut a
save short; :func:`quiet_casadi` drops the ``WARNING("KeyboardInterruptException")``
line CasADi prints on stderr when a signal stops IPOPT, which the command's own
"interrupted" line replaces.
"""

from __future__ import annotations

import contextlib
import signal
import sys
import threading
from collections.abc import Iterator

__all__ = ["Interrupted", "install", "restore", "settle", "pending", "check", "clear", "converting",
           "shielded", "quiet_casadi"]

#: the signals :func:`install` handles
HANDLED = (signal.SIGINT, signal.SIGTERM)

_pending: int | None = None
_shield_depth = 0


class Interrupted(KeyboardInterrupt):
    """The process received SIGINT or SIGTERM.

    Attributes
    ----------
    signum : int
        The signal number.
    exit_code : int
        ``128 + signum`` (130 for SIGINT, 143 for SIGTERM), the shell convention.
    """

    def __init__(self, signum: int = signal.SIGINT) -> None:
        self.signum = int(signum)
        self.exit_code = 128 + self.signum
        super().__init__(f"interrupted by {signal.Signals(self.signum).name}")


def _handler(signum: int, frame: object) -> None:
    global _pending
    _pending = int(signum)
    if _shield_depth == 0:
        raise Interrupted(signum)


def install() -> dict | None:
    """Install the recording handler for SIGINT and SIGTERM.

    Returns the handlers it replaced (for :func:`restore`), or None (and does
    nothing) outside the main thread, where Python cannot install signal handlers.
    """
    if threading.current_thread() is not threading.main_thread():
        return None
    previous = {sig: signal.getsignal(sig) for sig in HANDLED}
    for sig in HANDLED:
        signal.signal(sig, _handler)
    return previous


def restore(previous: dict | None) -> None:
    """Put back the handlers :func:`install` returned."""
    if previous is None or threading.current_thread() is not threading.main_thread():
        return
    for sig, handler in previous.items():
        if handler is not None:
            signal.signal(sig, handler)


def settle() -> bool:
    """Ignore SIGINT and SIGTERM from now on (the command ended; the process exits).

    A second Ctrl-C while the exit code is printed, or during the interpreter's
    shutdown, then changes nothing: no traceback, and no death by the signal
    (the interpreter resets Python-level handlers to the default action while it
    shuts down, but keeps ``SIG_IGN``). :func:`install` re-arms the handler.
    Returns False outside the main thread.
    """
    if threading.current_thread() is not threading.main_thread():
        return False
    for sig in HANDLED:
        signal.signal(sig, signal.SIG_IGN)
    return True


def pending() -> int | None:
    """The signal received since the last :func:`clear`, or None."""
    return _pending


def check() -> None:
    """Raise :class:`Interrupted` if a signal was received (a library may have swallowed it)."""
    if _pending is not None:
        raise Interrupted(_pending)


def clear() -> None:
    """Forget a received signal (tests; a command that handled it)."""
    global _pending
    _pending = None


@contextlib.contextmanager
def converting() -> Iterator[None]:
    """Turn any exception raised while a signal is pending into :class:`Interrupted`.

    Also raises :class:`Interrupted` on exit if the block completed although a
    signal arrived (a solver returned normally after swallowing it).
    """
    try:
        yield
    except KeyboardInterrupt:
        raise
    except Exception as exc:
        if _pending is not None:
            raise Interrupted(_pending) from exc
        raise
    check()


@contextlib.contextmanager
def shielded() -> Iterator[None]:
    """Record SIGINT/SIGTERM without raising while the block runs (a file being saved).

    A signal that arrives in the block is raised as :class:`Interrupted` when
    the block ends, so the save completes first. A signal received before the
    block (the one whose handler is saving) is not raised again here.
    """
    global _shield_depth
    before = _pending
    _shield_depth += 1
    try:
        yield
    finally:
        _shield_depth -= 1
    if _shield_depth == 0 and _pending is not None and before is None:
        raise Interrupted(_pending)


#: the CasADi message printed when a signal interrupts one of its solvers
_CASADI_INTERRUPT = 'WARNING("KeyboardInterruptException")'
_CASADI_PREFIX = "CasADi - "


class _CasadiFilter:
    """A text stream that forwards everything but CasADi's interrupt warning.

    CasADi writes its messages in pieces (``"CasADi - "``, the date, ...), so a
    write that starts a CasADi message is held until its line is complete; the
    line is dropped if it is the interrupt warning and a signal was received.
    """

    def __init__(self, stream) -> None:
        self._stream = stream
        self._held = ""

    def write(self, text: str) -> int:
        self._held += text
        while self._held:
            if self._held.startswith(_CASADI_PREFIX) or _CASADI_PREFIX.startswith(self._held):
                line, newline, rest = self._held.partition("\n")
                if not newline:  # the rest of the CasADi line is still to come
                    break
                self._held = rest
                if not (_pending is not None and _CASADI_INTERRUPT in line):
                    self._stream.write(line + newline)
            else:
                self._stream.write(self._held)
                self._held = ""
        return len(text)

    def release(self) -> None:
        """Write out a held partial line."""
        if self._held:
            self._stream.write(self._held)
            self._held = ""

    def flush(self) -> None:
        self._stream.flush()

    def __getattr__(self, name: str):
        return getattr(self._stream, name)


@contextlib.contextmanager
def quiet_casadi() -> Iterator[None]:
    """Drop CasADi's ``KeyboardInterruptException`` warning from ``sys.stderr`` in the block.

    Only that warning, and only once a signal was received: every other line,
    CasADi's included, passes unchanged.
    """
    stream = sys.stderr
    if isinstance(stream, _CasadiFilter) or stream is None:
        yield
        return
    filt = _CasadiFilter(stream)
    sys.stderr = filt
    try:
        yield
    finally:
        if sys.stderr is filt:
            sys.stderr = stream
        filt.release()
