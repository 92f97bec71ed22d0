"""SIGINT and SIGTERM that no library can swallow or mangle.

A signal that arrives while CasADi or IPOPT runs reaches Python through the
library's own interrupt check, which may turn the ``KeyboardInterrupt`` into a
``SystemError``/``RuntimeError`` or into a normal return with a "user requested
stop" status. So the handler installed by :func:`install` records the signal
before it raises: :func:`check` (called after every solver call) raises it again
where the library swallowed it, and :func:`converting` turns whatever exception
escapes while a signal is pending into :class:`Interrupted`, which commands
catch (it is a ``KeyboardInterrupt``) to save what they computed.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator

__all__ = ["Interrupted", "install", "pending", "check", "clear", "converting"]

#: the signals :func:`install` handles
HANDLED = (signal.SIGINT, signal.SIGTERM)

_pending: int | None = None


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
    raise Interrupted(signum)


def install() -> bool:
    """Install the recording handler for SIGINT and SIGTERM.

    Returns False (and does nothing) outside the main thread, where Python cannot
    install signal handlers.
    """
    if threading.current_thread() is not threading.main_thread():
        return False
    for sig in HANDLED:
        signal.signal(sig, _handler)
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
