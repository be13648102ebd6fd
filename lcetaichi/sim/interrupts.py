"""Ctrl-C and SIGTERM as a request that the stage loop acts on at its next safe point.

Python raises KeyboardInterrupt wherever the main thread happens to be: inside a state update,
a finaliser (where it is printed as "Exception ignored" and lost) or a half-written file.
While a run's stages go, `catching_signals` turns SIGINT and SIGTERM into a `StopRequest`
instead; the stage loop (`sim.stages`) checks it between two units of work, writes a checkpoint
of the state there and raises `Interrupted`.  A second signal, or one outside the stages (while
the kernels compile, say), raises `Interrupted` at once.  The exit status of an interrupted
command is 128 + the signal number: 130 for SIGINT, 143 for SIGTERM.
"""

from __future__ import annotations

import signal
import threading
from contextlib import contextmanager

SIGNALS = (signal.SIGINT, signal.SIGTERM)


class Interrupted(KeyboardInterrupt):
    """A run stopped by a signal.  signum: which (SIGINT for a plain Ctrl-C or a
    KeyboardInterrupt from Python); time_s: the physical time reached; checkpoint_s: the time of
    the checkpoint written at the stop (None: none written)."""

    def __init__(self, signum: int = signal.SIGINT, message: str | None = None,
                 time_s: float | None = None, checkpoint_s: float | None = None):
        self.signum, self.time_s, self.checkpoint_s = int(signum), time_s, checkpoint_s
        super().__init__(message or f"interrupted by {signal.Signals(signum).name}")

    @property
    def exit_code(self) -> int:
        return 128 + self.signum


class StopRequest:
    """The signal received while the stages run (None: none).  `armed`: whether the stage loop
    is there to act on it; when not, a signal raises at once.  Inside `abortable()` (work that
    is no part of the state, such as drawing a live frame, which can take seconds) the signal
    is recorded and raises there too, so that work is dropped and the loop goes on to its safe
    point."""

    def __init__(self):
        self.signum: int | None = None
        self.armed = False
        self._abortable = False

    @property
    def requested(self) -> bool:
        return self.signum is not None

    def __call__(self, signum, frame) -> None:
        if self.armed and self.signum is None:
            self.signum = int(signum)
            if not self._abortable:
                return
        raise Interrupted(signum)

    def abortable(self, work, *args) -> None:
        """work(*args), unless a stop is already requested; a signal inside it cuts it short
        (the request stays set: the stop comes at the next safe point)."""
        if self.requested:
            return
        self._abortable = True
        try:
            work(*args)
        except Interrupted:
            if not self.requested:  # not a signal of ours
                raise
        finally:
            self._abortable = False


@contextmanager
def catching_signals():
    """A StopRequest that SIGINT and SIGTERM set while the block runs (the old handlers are put
    back after; a signal ignored when the block starts stays ignored).  Outside the main thread no handler can be installed: the request then never
    fires, and Python's own KeyboardInterrupt stops the run as before."""
    request = StopRequest()
    if threading.current_thread() is not threading.main_thread():
        yield request
        return
    # a signal the process was started to ignore (SIGINT of a shell's background job) stays so
    old = {s: signal.signal(s, request) for s in SIGNALS if signal.getsignal(s) is not signal.SIG_IGN}
    try:
        yield request
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)
