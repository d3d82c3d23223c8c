"""Fresh joint states for realtime streaming (pure, no ROS).

In realtime timing the trial manager samples the latest joint state at every tick. A state that
is not newer (by its header stamp) than the one the previous tick used means the arm's
driver has stopped publishing (a dead simulator, a hung joint state broadcaster): streaming on
would apply the rest of the trial blind and record identical states as if they were measured.
Each tick therefore needs a state stamped after the previous tick's state, received within
``limit`` sample periods of the tick; otherwise the trial aborts with :func:`stale_reason`.
"""

from __future__ import annotations

from typing import Sequence


def newest_fresh(stamps_ns: Sequence[int], previous_ns: int | None) -> int | None:
    """Index of the newest state stamped after ``previous_ns``, or None if there is none.

    Parameters
    ----------
    stamps_ns : sequence of int
        Header stamps of the states received so far, in arrival order [ns].
    previous_ns : int or None
        Stamp of the state the previous tick used (None: any state is fresh).

    Returns
    -------
    int or None
    """
    if not stamps_ns:
        return None
    index = len(stamps_ns) - 1
    if previous_ns is not None and stamps_ns[index] <= previous_ns:
        return None
    return index


def stale_reason(sample: int, previous_ns: int | None, waited_s: float) -> str:
    """Why a realtime trial stops for want of a fresh joint state.

    Parameters
    ----------
    sample : int
        Index of the state in the trial that had no fresh measurement.
    previous_ns : int or None
        Stamp of the last state used [ns].
    waited_s : float
        How long after the tick the trial manager waited for one [s].

    Returns
    -------
    str
    """
    since = "" if previous_ns is None else f" stamped after {previous_ns * 1e-9:.3f} s"
    return (f"stale joint state: no state{since} within {waited_s:.3f} s of the tick at sample "
            f"{sample} (the arm's driver stopped publishing)")
