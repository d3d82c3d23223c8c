"""What a fault test measured, kept for the fault matrix (``docs/FAULTS.md``).

Each fault test calls :func:`record` with the row it proved. With ``AIMOLE_FAULT_LOG`` set to a
directory, the row is written there as ``<fault id>.json``; ``scripts/fault_matrix.py`` renders
the directory as the table in ``docs/FAULTS.md`` (``make faults`` does both). Without the
variable nothing is written.
"""

from __future__ import annotations

import json
import os
from pathlib import Path


def record(fault_id: str, fault: str, detection: str, reaction: str,
           time_to_zero_s: float | None, data_kept: str) -> None:
    """Keep one measured row of the fault matrix.

    Parameters
    ----------
    fault_id : str
        File name of the row (sorts the table).
    fault : str
        The fault injected.
    detection : str
        What noticed it.
    reaction : str
        What the stack did (the logged reason, the exit code).
    time_to_zero_s : float or None
        Measured time from the fault to the first zero-torque command on the command topic [s];
        None when not measured: a fault refused before any torque is commanded, met between
        trials, or stopping the recorder (the trial manager's reaction to a recorder that left
        is timed where the recorder is killed).
    data_kept : str
        What the bag holds afterwards, as checked by the test.
    """
    directory = os.environ.get("AIMOLE_FAULT_LOG")
    if not directory:
        return
    path = Path(directory)
    path.mkdir(parents=True, exist_ok=True)
    row = {"fault": fault, "detection": detection, "reaction": reaction,
           "time_to_zero_s": time_to_zero_s, "data_kept": data_kept}
    (path / f"{fault_id}.json").write_text(json.dumps(row, indent=1) + "\n", encoding="utf-8")
