"""The store's row helpers: the observation columns, a row as a record, the grid cell, read errors.

Why a module of its own: the store and the tiered recall (``perception.memory.tiers``) both
read observation rows, and both turn SQLite's read errors into the one documented error.
"""

from __future__ import annotations

import functools
import math
import sqlite3
from typing import Sequence

from perception.memory.files import MemoryFileError
from perception.memory.records import MemoryRecord

#: The planar grid cell, metres, of the place index (``query_near``).
CELL_M = 1.0

OBS_COLUMNS = "o.id, o.label, d.text, o.x, o.y, o.z, o.stamp, o.source, o.confidence, o.stale, o.frame"


def reads(method):
    """Turns SQLite's errors of a read (file corrupted or removed under us, store closed) into
    :class:`MemoryFileError`, so callers handle one documented error."""
    @functools.wraps(method)
    def wrapper(self, *args, **kwargs):
        try:
            return method(self, *args, **kwargs)
        except sqlite3.Error as error:
            raise MemoryFileError(f"could not read {self.path}: {error}") from error
    return wrapper


def cell(value: float) -> int:
    """The grid cell index of a coordinate."""
    return int(math.floor(value / CELL_M))


def row_to_observation(row: Sequence) -> MemoryRecord:
    """A row of :data:`OBS_COLUMNS` as a :class:`MemoryRecord`."""
    return MemoryRecord(id=int(row[0]), label=row[1], description=row[2], position=(row[3], row[4], row[5]),
                        stamp=float(row[6]), source=row[7], confidence=float(row[8]), stale=bool(row[9]),
                        frame=row[10])
