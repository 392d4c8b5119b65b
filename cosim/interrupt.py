"""Ctrl-C during a co-simulation: stop between two communication steps, never inside an FMU call.

A SIGINT that arrives while an FMU runs Python code (ours are pythonfmu FMUs in this process) would raise
KeyboardInterrupt inside that FMU, which reports it as a fatal error of the FMU. While `InterruptGuard` is
active, the first SIGINT only sets `requested`; `between_steps(progress)` wraps the master's progress callback
(called after every recorded step) so that the run stops there with the rows so far kept. A second SIGINT
interrupts at once, as usual. Outside the main thread (where signal handlers cannot be set) nothing changes.
"""
from __future__ import annotations

import signal
import threading


class InterruptGuard:
    """Context manager: defer SIGINT to the end of the current step (see the module doc)."""

    def __init__(self):
        self.requested = False
        self._previous = None

    def __enter__(self) -> "InterruptGuard":
        if threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGINT, self._handle)
        return self

    def __exit__(self, *exc) -> None:
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)
            self._previous = None

    def _handle(self, signum, frame) -> None:
        if self.requested:                        # the second Ctrl-C: stop now
            raise KeyboardInterrupt
        self.requested = True

    def between_steps(self, progress=None):
        """A progress callback progress(k, n) that raises KeyboardInterrupt once an interrupt was requested."""
        def step_done(k: int, n: int) -> None:
            if progress is not None:
                progress(k, n)
            if self.requested:
                raise KeyboardInterrupt
        return step_done
