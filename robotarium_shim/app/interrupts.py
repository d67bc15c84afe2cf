"""SIGTERM and SIGHUP handled like Ctrl-C while a run steps, so that what it logged is
written: ``hetcov run`` (:mod:`robotarium_shim.app.experiment`) and the exported Robotarium
submission (a time limit that stops it) both use :func:`interrupt_signals`.

This module is copied into the Robotarium export (``hetcov_interrupts.py``): standard
library only.
"""

from __future__ import annotations

import contextlib
import signal
import threading


class Interrupted(KeyboardInterrupt):
    """SIGTERM or SIGHUP during a run: handled like Ctrl-C (what was logged is written)."""


@contextlib.contextmanager
def interrupt_signals():
    """Turn SIGTERM and SIGHUP into :class:`Interrupted` while a run steps (main thread only;
    elsewhere the signals keep their handlers)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame):
        raise Interrupted(signal.Signals(signum).name)

    wanted = [getattr(signal, name) for name in ("SIGTERM", "SIGHUP") if hasattr(signal, name)]
    previous = {sig: signal.signal(sig, handler) for sig in wanted}
    try:
        yield
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)
