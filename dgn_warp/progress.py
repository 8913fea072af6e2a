"""The progress bar every long stage shows (synthesis steps, validated grasps)."""

from __future__ import annotations

import contextlib
import signal
import threading


def progress_bar(total: int, desc: str, unit: str, enabled: bool):
    """A tqdm bar over ``total`` ``unit``s, drawn only when ``enabled``; use it as a context manager."""
    from tqdm.auto import tqdm  # here: tqdm is needed only once a bar is shown

    with _signals_deferred():
        return tqdm(total=total, desc=desc, unit=unit, disable=not enabled, dynamic_ncols=True, leave=True)


@contextlib.contextmanager
def _signals_deferred():
    """Hold Ctrl-C and SIGTERM until the block ends, then deliver them to their own handlers.

    Why: tqdm draws the bar before its constructor has finished; a Ctrl-C that lands in between leaves a half-built
    bar whose destructor fails, and Python prints that failure as a traceback on the user's terminal. Signal
    handlers can only be swapped in the main thread; elsewhere the block runs as is."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pending: list[int] = []
    caught = (signal.SIGINT, signal.SIGTERM)
    previous = {s: signal.signal(s, lambda signum, frame: pending.append(signum)) for s in caught}
    try:
        yield
    finally:
        for s, handler in previous.items():
            if handler is not None:  # None: a handler set outside Python, which cannot be put back from here
                signal.signal(s, handler)
        for s in dict.fromkeys(pending):
            signal.raise_signal(s)
