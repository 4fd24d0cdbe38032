"""The seen map as a recording carries it and as a picture draws it: one value per cell, a Foxglove grid, a tint.

Why a module: the ``--save`` picture, the recording's ``/seen_map`` channel and the movie's
inset must agree on what a cell says and how it looks, or a person comparing them would see
three maps. A cell's state is one small integer (:data:`UNKNOWN`, :data:`FREE`,
:data:`SEEN`, :data:`OCCUPIED`), computed once from the blackboard's
``perception.exploration.SeenMap``; the grid message carries it (with the camera's *seen*
flag kept apart, so a seen crate face stays seen) plus an RGBA colour per cell, so
Foxglove's 3D panel draws the map with no plugin; the tint draws it on any top-down image
given the image's pixel-to-world mapping.

Everything here reads a map and writes a copy: nothing is kept that the run could see.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Optional

import cv2
import numpy as np
from foxglove import messages as fxm

from treehound.recording import topics
from treehound.recording.messages import stamp

#: Cell states, as the grid's ``state`` field holds them.
UNKNOWN, FREE, SEEN, OCCUPIED = 0, 1, 2, 3
#: What each state means, in a legend's words.
STATE_WORDS = {SEEN: "seen", FREE: "free, not seen", OCCUPIED: "occupied"}
#: BGR tint of each state on a top-down picture (UNKNOWN is left as the picture is).
TINTS = {SEEN: (130, 215, 130), FREE: (120, 200, 245), OCCUPIED: (60, 60, 60)}
#: How much of the tint covers the picture under it.
ALPHA = {SEEN: 0.55, FREE: 0.45, OCCUPIED: 0.8}
#: The grid's fields: byte offset of each within a cell (all uint8).
FIELDS = ("state", "seen", "red", "green", "blue", "alpha")
#: Robot seconds between two grids on the recording (and one more at the end).
EVERY_S = 1.0
#: The protobuf ``NumericType`` of a uint8 field (foxglove's PackedElementField).
_UINT8 = 1


class SeenGridError(ValueError):
    """A grid message that is not one this module wrote (fields, strides, sizes)."""


def cell_states(occupied: np.ndarray, free: np.ndarray, seen: np.ndarray) -> np.ndarray:
    """Each cell's state: occupied over seen over free-not-seen over unknown.

    Args:
        occupied, free, seen: boolean arrays of one shape (a ``SeenMap``'s, indexed ``[ix, iy]``).

    Returns:
        uint8 array of that shape.
    """
    state = np.full(np.shape(occupied), UNKNOWN, dtype=np.uint8)
    state[free] = FREE
    state[seen] = SEEN
    state[occupied] = OCCUPIED
    return state


@dataclass(frozen=True)
class SeenGrid:
    """A copy of a seen map's cells: what a picture draws and a recording carries.

    Attributes:
        origin: world ``(x, y)`` of cell ``(0, 0)``'s lower corner.
        resolution: side of a cell, metres.
        state: uint8 ``[ix, iy]``, see :func:`cell_states`.
        seen: bool ``[ix, iy]``: the camera has looked at the cell (an occupied cell too).
    """

    origin: tuple[float, float]
    resolution: float
    state: np.ndarray
    seen: np.ndarray

    @classmethod
    def from_map(cls, seen_map: Any) -> Optional["SeenGrid"]:
        """A copy of a ``perception.exploration.SeenMap`` (None while it has no cells)."""
        if seen_map is None or seen_map.origin is None:
            return None
        return cls((float(seen_map.origin[0]), float(seen_map.origin[1])), float(seen_map.resolution),
                   cell_states(seen_map.occupied, seen_map.free, seen_map.seen), np.array(seen_map.seen, dtype=bool))

    def known_bounds(self) -> Optional[tuple[float, float, float, float]]:
        """``(x_min, y_min, x_max, y_max)`` of the cells that are not unknown (None: none are)."""
        ix, iy = np.nonzero(self.state != UNKNOWN)
        if ix.size == 0:
            return None
        r, (x0, y0) = self.resolution, self.origin
        return x0 + ix.min() * r, y0 + iy.min() * r, x0 + (ix.max() + 1) * r, y0 + (iy.max() + 1) * r

    def state_at(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """The state of the cell under each world point (:data:`UNKNOWN` outside the grid)."""
        ix = np.floor((np.asarray(x) - self.origin[0]) / self.resolution).astype(np.int64)
        iy = np.floor((np.asarray(y) - self.origin[1]) / self.resolution).astype(np.int64)
        nx, ny = self.state.shape
        inside = (ix >= 0) & (iy >= 0) & (ix < nx) & (iy < ny)
        out = np.full(ix.shape, UNKNOWN, dtype=np.uint8)
        out[inside] = self.state[ix[inside], iy[inside]]
        return out


def to_message(grid: SeenGrid, now: float, frame_id: str = topics.WORLD_FRAME) -> fxm.Grid:
    """The grid as a ``foxglove.Grid`` stamped at robot time ``now``: its pose is cell (0, 0)'s
    lower corner in ``frame_id`` (the odometry/world frame the map is kept in), rows along y."""
    nx, ny = grid.state.shape
    cells = np.zeros((ny, nx, len(FIELDS)), dtype=np.uint8)  # y-major rows, as the schema reads them
    cells[:, :, 0] = grid.state.T
    cells[:, :, 1] = grid.seen.T
    for state, bgr in TINTS.items():
        mask = grid.state.T == state
        cells[mask, 2:5] = bgr[::-1]
        cells[mask, 5] = int(round(255 * ALPHA[state]))
    fields = [fxm.PackedElementField(name=name, offset=i, type=fxm.PackedElementFieldNumericType.Uint8)
              for i, name in enumerate(FIELDS)]
    return fxm.Grid(timestamp=stamp(now), frame_id=frame_id,
                    pose=fxm.Pose(position=fxm.Vector3(x=grid.origin[0], y=grid.origin[1], z=0.0),
                                  orientation=fxm.Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)),
                    column_count=nx, cell_size=fxm.Vector2(x=grid.resolution, y=grid.resolution),
                    row_stride=nx * len(FIELDS), cell_stride=len(FIELDS), fields=fields, data=cells.tobytes())


def from_message(message: Any) -> SeenGrid:
    """A decoded ``foxglove.Grid`` (the reader's protobuf) back as a :class:`SeenGrid`.

    Raises:
        SeenGridError: no uint8 ``state`` field, strides or data that do not fit, cells that
            are not square, or a rotated grid.
    """
    offsets = {f.name: f.offset for f in message.fields if int(f.type) == _UINT8}
    if "state" not in offsets:
        raise SeenGridError("the grid has no uint8 'state' field")
    nx, cell, row = int(message.column_count), int(message.cell_stride), int(message.row_stride)
    data = bytes(message.data)
    if nx <= 0 or cell <= max(offsets.values()) or row < nx * cell or len(data) % row:
        raise SeenGridError(f"the grid's strides do not fit its data ({nx} columns, cell {cell} B, row {row} B, "
                            f"{len(data)} B)")
    size = message.cell_size
    q = message.pose.orientation
    if not (size.x > 0 and abs(size.x - size.y) < 1e-9):
        raise SeenGridError(f"the grid's cells are not square ({size.x} x {size.y} m)")
    if abs(abs(q.w) - 1.0) > 1e-9 and (q.x or q.y or q.z):
        raise SeenGridError("the grid is rotated in its frame")
    rows = np.frombuffer(data, dtype=np.uint8).reshape(-1, row)[:, :nx * cell].reshape(-1, nx, cell)
    state = rows[:, :, offsets["state"]].T.copy()
    seen = rows[:, :, offsets["seen"]].T != 0 if "seen" in offsets else state == SEEN
    return SeenGrid((float(message.pose.position.x), float(message.pose.position.y)), float(size.x), state, seen)


def tint(image: np.ndarray, grid: Optional[SeenGrid],
         world_of: Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]) -> None:
    """Tints ``image`` (BGR, in place) by the state of the cell under each pixel's centre.

    Args:
        image: the top-down picture.
        grid: the map (None: nothing is drawn).
        world_of: pixel columns and rows (arrays) -> world ``(x, y)`` of the pixels' centres.
    """
    if grid is None:
        return
    rows, cols = np.mgrid[0:image.shape[0], 0:image.shape[1]]
    x, y = world_of(cols + 0.5, rows + 0.5)
    state = grid.state_at(x, y)
    for value, bgr in TINTS.items():
        mask = state == value
        if mask.any():
            a = ALPHA[value]
            image[mask] = (image[mask] * (1.0 - a) + np.array(bgr, dtype=float) * a).round().astype(np.uint8)


def tinted(background: "tuple[int, int, int] | np.ndarray", state: int) -> np.ndarray:
    """The colour a pixel of ``background`` takes under a cell of ``state`` (as :func:`tint` draws it)."""
    if state not in TINTS:
        return np.asarray(background, dtype=np.uint8)
    a = ALPHA[state]
    return (np.asarray(background, dtype=float) * (1.0 - a) + np.array(TINTS[state], dtype=float) * a
            ).round().astype(np.uint8)


def legend(image: np.ndarray, x: int, y: int, extra: tuple[tuple[str, tuple[int, int, int]], ...] = ()) -> None:
    """One legend line from ``(x, y)`` (its baseline): a swatch and the words of each state, then ``extra``."""
    for words, bgr in [*((STATE_WORDS[s], tuple(int(c) for c in tinted((235, 235, 235), s))) for s in TINTS), *extra]:
        cv2.rectangle(image, (x, y - 9), (x + 10, y + 1), bgr, -1)
        cv2.rectangle(image, (x, y - 9), (x + 10, y + 1), (90, 90, 90), 1)
        cv2.putText(image, words, (x + 14, y), cv2.FONT_HERSHEY_PLAIN, 0.9, (30, 30, 30), 1, cv2.LINE_AA)
        x += 14 + cv2.getTextSize(words, cv2.FONT_HERSHEY_PLAIN, 0.9, 1)[0][0] + 12


class GridWriter:
    """Puts the blackboard's seen map on a recording's grid channel every :data:`EVERY_S` robot seconds.

    Args:
        channel: a ``foxglove.channels.GridChannel``.
        read_map: returns the map now (the blackboard's ``/seen_map``, or None).
        every_s: robot seconds between two grids.
    """

    def __init__(self, channel: Any, read_map: Callable[[], Any], every_s: float = EVERY_S) -> None:
        self.channel = channel
        self.read_map = read_map
        self.every_s = every_s
        self.last: Optional[float] = None
        self.written = 0

    def tick(self, now: float, force: bool = False) -> None:
        """Writes the map as it is at ``now`` when its time has come (or ``force``: the run's end)."""
        if not force and self.last is not None and now - self.last < self.every_s - 1e-9:
            return
        grid = SeenGrid.from_map(self.read_map())
        if grid is None:
            return
        self.channel.log(to_message(grid, now), log_time=topics.to_ns(now))
        self.last = now
        self.written += 1
