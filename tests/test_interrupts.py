"""A Ctrl-C is never lost: it is recorded as a flag, wherever the main thread is."""

from __future__ import annotations

import gc
import os
import signal

from aimole_ros.interrupts import Interrupts


class _SignalsWhenCollected:
    """Sends SIGINT to this process from its finaliser, as a Ctrl-C during garbage collection."""

    def __del__(self) -> None:
        os.kill(os.getpid(), signal.SIGINT)
        sum(range(1000))  # bytecode after the signal: Python runs the handler here, in __del__


def test_an_interrupt_inside_a_finaliser_is_recorded():
    # With Python's default handler the KeyboardInterrupt raised inside __del__ is printed as
    # "Exception ignored" and lost; that is how `aimole experiment` could exit 0 after Ctrl-C.
    previous = signal.getsignal(signal.SIGINT)
    with Interrupts() as interrupts:
        assert not interrupts
        _SignalsWhenCollected()
        gc.collect()
        assert interrupts and interrupts.received == signal.SIGINT
    assert signal.getsignal(signal.SIGINT) is previous  # handlers restored


def test_sigterm_counts_as_an_interrupt_and_the_first_signal_is_kept():
    with Interrupts() as interrupts:
        os.kill(os.getpid(), signal.SIGTERM)
        sum(range(1000))
        os.kill(os.getpid(), signal.SIGINT)
        sum(range(1000))
        assert interrupts.received == signal.SIGTERM
