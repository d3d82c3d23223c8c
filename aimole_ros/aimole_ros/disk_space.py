"""Free disk space for a recording (pure apart from one ``statvfs``)."""

from __future__ import annotations

import os
import shutil
from pathlib import Path


def bag_bytes(path: str | os.PathLike[str]) -> int:
    """Size of the closed split files (``*.mcap``) of a bag directory [bytes].

    Parameters
    ----------
    path : path-like
        The bag directory.

    Returns
    -------
    int
    """
    root = Path(path)
    return sum(f.stat().st_size for f in root.glob("*.mcap")) if root.exists() else 0


def space_problem(path: str | os.PathLike[str], min_free_bytes: int,
                  max_bag_bytes: int = 0) -> str | None:
    """Why a bag at ``path`` must not grow further, or None.

    Parameters
    ----------
    path : path-like
        The bag directory (it need not exist yet: its nearest existing parent is measured).
    min_free_bytes : int
        Least free space to keep on its file system [bytes].
    max_bag_bytes : int
        Largest size of the bag's closed splits [bytes]; 0 for no limit (a quota, e.g. on a
        shared disk).

    Returns
    -------
    str or None
        One sentence with the figures, or None when there is room.
    """
    if max_bag_bytes and bag_bytes(path) > max_bag_bytes:
        return (f"the bag {path} holds {bag_bytes(path) / 1e6:.3f} MB, more than max_bag_bytes "
                f"{max_bag_bytes / 1e6:.3f} MB")
    existing = Path(path).absolute()
    while not existing.exists() and existing != existing.parent:
        existing = existing.parent
    free = shutil.disk_usage(existing).free
    if free < min_free_bytes:
        return (f"only {free / 1e6:.1f} MB free on the file system of {path}, less than "
                f"min_free_bytes {min_free_bytes / 1e6:.1f} MB")
    return None
