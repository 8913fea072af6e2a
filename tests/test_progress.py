"""The progress bar: an interrupt while the bar is being built waits until the bar is whole."""

import signal

import pytest

from dgn_warp.progress import progress_bar


def test_ctrl_c_while_a_bar_is_built_is_delivered_once_it_is_whole(monkeypatch):
    """tqdm draws its first frame inside its constructor; a Ctrl-C landing there used to leave a half-built bar
    whose destructor printed a traceback (tests/test_interrupts.py caught it, timing-dependent). Here the Ctrl-C
    is raised inside a stand-in constructor, deterministically."""
    import tqdm.auto

    built = []

    class Bar:
        def __init__(self, **kwargs):
            signal.raise_signal(signal.SIGINT)  # as a Ctrl-C landing while the first frame is drawn
            self.whole = True
            built.append(self)

    monkeypatch.setattr(tqdm.auto, "tqdm", Bar)
    before = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    with pytest.raises(KeyboardInterrupt):
        progress_bar(10, "synth", "step", True)
    assert len(built) == 1 and built[0].whole
    assert (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)) == before


def test_a_bar_without_interrupts_is_a_tqdm_bar():
    with progress_bar(3, "validate", "grasp", True) as bar:
        bar.update(3)
    assert bar.n == 3 and bar.total == 3
