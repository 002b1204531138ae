"""SIGINT and SIGTERM during a run: stop at a safe point, keep what finished, exit 130 / 143.

``graspdemo run`` installs the handlers for the duration of the run (:func:`handling`); nothing
else changes the process's signal handling. With the handlers in place:

* inside a :func:`deferred` block (the episode loop and the writing of its files) the first
  signal only sets a flag; the loop asks :func:`requested` before each controller step and ends
  the episode there, and the code after it writes what finished;
* outside such a block (calibration, set-up, waiting for worker processes) the first signal
  raises :class:`Interrupted`, which the sweep catches to write the summary of the episodes
  that finished;
* a second signal exits at once: one line on stderr, exit 128 + the signal's number, worker
  processes terminated, nothing more written. A repeat within DUPLICATE_WINDOW_S of the first is
  taken for the same request and ignored: ``timeout -s INT`` and ``kill`` of a process group
  deliver one request to the process twice (to it, then to its group).

Without :func:`handling` (library use, tests) :func:`requested` is always None and signals keep
Python's defaults.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import threading
import time
from contextlib import contextmanager

SIGNALS = (signal.SIGINT, signal.SIGTERM)
DUPLICATE_WINDOW_S = 1.0  # a second signal sooner than this after the first is the same request


class Interrupted(BaseException):
    """A signal arrived outside a :func:`deferred` block (a BaseException, as KeyboardInterrupt is,
    so that ``except Exception`` in the code it passes through does not swallow it)."""

    def __init__(self, name: str):
        super().__init__(name)
        self.signal = name


_state = {"signal": None, "at": 0.0, "deferred": 0, "program": "graspdemo", "installed": False}


def requested() -> str | None:
    """The name of the signal received ("SIGINT" or "SIGTERM"), or None."""
    return _state["signal"]


def exit_code(name: str | None = None) -> int:
    """128 + the signal's number: 130 for SIGINT, 143 for SIGTERM (``name`` default: the one received)."""
    return 128 + int(signal.Signals[name or requested()])


def _exit_now(name: str) -> None:
    """The second signal: one line, terminate worker processes, leave without cleaning up."""
    os.write(2, f"{_state['program']}: interrupted again ({name}); exiting at once, nothing more written\n".encode())
    for child in multiprocessing.active_children():
        child.terminate()
    os._exit(exit_code(name))


def _handle(signum, frame) -> None:
    name = signal.Signals(signum).name
    if _state["signal"] is not None:
        if time.monotonic() - _state["at"] < DUPLICATE_WINDOW_S:
            return
        _exit_now(name)
    _state.update(signal=name, at=time.monotonic())
    if _state["deferred"] == 0:
        raise Interrupted(name)


@contextmanager
def handling(program: str):
    """Handle SIGINT and SIGTERM as the module docstring says for the block, then restore the
    previous handlers. ``program`` starts the line printed on a second signal. In a thread other
    than the main one (where Python cannot set handlers) the block runs with the defaults."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {s: signal.getsignal(s) for s in SIGNALS}
    _state.update(signal=None, deferred=0, program=program, installed=True)
    for s in SIGNALS:
        signal.signal(s, _handle)
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        _state.update(signal=None, deferred=0, installed=False)


def reinstall() -> None:
    """Set this module's handlers again, after a library replaced them (``ray.init`` sets its own
    SIGTERM handler, which calls ``sys.exit(15)``); nothing outside :func:`handling`."""
    if _state["installed"]:
        for s in SIGNALS:
            signal.signal(s, _handle)


def note(name: str) -> None:
    """Record signal ``name`` as received, as the handler does inside a :func:`deferred` block (for a
    signal that a library's own handler caught first)."""
    if _state["signal"] is None:
        _state.update(signal=name, at=time.monotonic())


@contextmanager
def deferred():
    """Within the block a first signal sets the flag only; the code polls :func:`requested`."""
    _state["deferred"] += 1
    try:
        yield
    finally:
        _state["deferred"] -= 1


def ignore_sigint() -> None:
    """Pool-worker initializer: a Ctrl-C reaches the whole process group, and the parent alone
    decides (it terminates the workers); a worker's own KeyboardInterrupt would print a traceback."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
