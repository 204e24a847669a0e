"""Interrupts at safe points: a Ctrl-C during a computation takes effect between two steps,
never inside compiled code.

CasADi's compiled functions, numpy and scipy can be interrupted anywhere when SIGINT raises
KeyboardInterrupt in the middle of them: a half-evaluated Function returns garbage that reads as
a failed corrector step (a different curve, silently) or a NaN matrix (an error far from the
cause). Inside :func:`deferred`, SIGINT only sets a flag; :func:`checkpoint`, called by the
continuation engine at every step and by the Newton loop at every iteration, raises
:class:`Interrupted` there. A second SIGINT raises KeyboardInterrupt at once, for code that
reaches no checkpoint. Outside :func:`deferred` nothing changes.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from typing import Iterator

_requested = threading.Event()
_active = False


class Interrupted(KeyboardInterrupt):
    """Raised at a checkpoint after SIGINT inside :func:`deferred`."""


def checkpoint() -> None:
    """Raise :class:`Interrupted` if an interrupt was asked for."""
    if _requested.is_set():
        _requested.clear()
        raise Interrupted()


@contextlib.contextmanager
def deferred() -> Iterator[None]:
    """SIGINT sets a flag that the next :func:`checkpoint` acts on (main thread only)."""
    global _active
    if threading.current_thread() is not threading.main_thread() or _active:
        yield
        return

    def handler(signum, frame):  # noqa: ARG001 - signal handler signature
        if _requested.is_set():
            raise KeyboardInterrupt()
        _requested.set()

    previous = signal.signal(signal.SIGINT, handler)
    _active = True
    try:
        yield
    finally:
        # an interrupt after the last checkpoint (while a finished result is being written)
        # is dropped: the result is whole, and the caller checks once more before writing
        signal.signal(signal.SIGINT, previous)
        _active = False
        _requested.clear()
