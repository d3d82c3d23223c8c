"""A Ctrl-C is never lost: :class:`aimole_ros.node_main.StopRequest` records it as a flag,
wherever the main thread is, and the waiting loops raise it where it is safe."""

from __future__ import annotations

import gc
import os
import signal

import pytest

from aimole_ros.node_main import StopRequest


class _SignalsWhenCollected:
    """Sends SIGINT to this process from its finaliser, as a Ctrl-C during garbage collection."""

    def __del__(self) -> None:
        os.kill(os.getpid(), signal.SIGINT)
        sum(range(1000))  # bytecode after the signal: Python runs the handler here, in __del__


def test_an_interrupt_inside_a_finaliser_is_recorded():
    # With Python's default handler the KeyboardInterrupt raised inside __del__ is printed as
    # "Exception ignored" and lost; that is how `aimole experiment` could exit 0 after Ctrl-C.
    previous = signal.getsignal(signal.SIGINT)
    stop = StopRequest()
    try:
        assert not stop.requested
        _SignalsWhenCollected()
        gc.collect()
        assert stop.requested
        with pytest.raises(KeyboardInterrupt):
            stop.check()
    finally:
        stop.restore()
    assert signal.getsignal(signal.SIGINT) is previous  # handlers restored


def test_sigterm_counts_as_an_interrupt():
    stop = StopRequest()
    try:
        stop.check()  # nothing requested: returns
        os.kill(os.getpid(), signal.SIGTERM)
        sum(range(1000))
        assert stop.requested
        with pytest.raises(KeyboardInterrupt):
            stop.check()
    finally:
        stop.restore()
