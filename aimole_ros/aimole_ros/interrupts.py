"""Ctrl-C and SIGTERM as a flag that cannot be lost.

Python's default SIGINT handler raises ``KeyboardInterrupt`` wherever the main thread happens to
be. Raised inside a finaliser (``__del__``, which rclpy's handles and the garbage collector run at
any moment) or a callback whose exceptions a library swallows, it is printed as "Exception
ignored" and lost: ``aimole experiment`` then ran on and could exit 0 after a Ctrl-C.
:class:`Interrupts` installs handlers that only record the signal; the caller's loops check it.
"""

from __future__ import annotations

import signal
from types import FrameType

#: The signals that stop an experiment.
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class Interrupts:
    """Record SIGINT/SIGTERM while active (a context manager); true once one arrived.

    Attributes
    ----------
    received : signal.Signals or None
        The first stop signal that arrived.
    """

    def __init__(self) -> None:
        self.received: signal.Signals | None = None
        self._previous: dict[int, object] = {}

    def _record(self, signum: int, frame: FrameType | None) -> None:
        if self.received is None:
            self.received = signal.Signals(signum)

    def __bool__(self) -> bool:
        return self.received is not None

    def __enter__(self) -> "Interrupts":
        for sig in STOP_SIGNALS:
            self._previous[sig] = signal.signal(sig, self._record)
        return self

    def __exit__(self, *exc_info: object) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
