"""The seen map where a person looks: the ``--save`` picture, the recording's ``/seen_map`` grid, the movie's inset.

One mission (the named world ``ball_behind_obstacle``, ground-truth detector, about 33 s of
robot time) is recorded once for the module; its final seen map is copied off the blackboard
as the run left it, and every test reads that run. The grid encoding is also checked on a
constructed map, whose sides differ so that a transposed grid cannot pass.
"""

from __future__ import annotations

import math
from typing import Any

import cv2
import numpy as np
import pytest
from mcap.reader import make_reader

import sim  # noqa: F401  (headless GL)
from behaviours import keys
from perception.exploration.seen_map import SeenMap
from sim.episode import run_episode
from treehound.pictures import Projection, path_picture, save_pictures
from treehound.recording import seen_grid, topics
from treehound.recording.movie import TopDown
from treehound.recording.reader import Record, Recording, RecordingFileError, seen_grids
from treehound.recording.recorder import Recorder
from treehound.recording.seen_grid import FREE, OCCUPIED, SEEN, UNKNOWN, SeenGrid, SeenGridError, tinted
from trees.driver import trace_poses

SCENARIO = "ball_behind_obstacle"
FLOOR = (235, 235, 235)


@pytest.fixture(scope="module")
def mission(tmp_path_factory):
    folder = tmp_path_factory.mktemp("seen_map")
    recorder = Recorder(folder / "run.mcap")
    episode = run_episode(SCENARIO, detector="truth", recorder=recorder, close=False)
    try:
        final = SeenGrid.from_map(keys.peek(keys.SEEN_MAP))  # the run's own map, before anything clears it
        next_view = keys.peek(keys.NEXT_VIEW)
        recorder.finish(episode.summary)
        files = save_pictures(episode, folder / "pictures")
    finally:
        episode.robot.close()
    assert recorder.error is None, recorder.error
    assert final is not None and final.seen.any()
    picture = cv2.imread(str(files[0]), cv2.IMREAD_COLOR)
    return {"episode": episode, "final": final, "next_view": next_view, "path": folder / "run.mcap",
            "picture": picture, "recording": Recording.open(folder / "run.mcap")}


def test_the_seen_map_channel_is_a_foxglove_grid(mission):
    with mission["path"].open("rb") as stream:
        summary = make_reader(stream).get_summary()
    (channel,) = [c for c in summary.channels.values() if c.topic == topics.SEEN_MAP]
    schema = summary.schemas[channel.schema_id]
    assert (schema.name, schema.encoding, channel.message_encoding) == ("foxglove.Grid", "protobuf", "protobuf")
    assert topics.SCHEMAS[topics.SEEN_MAP] == "foxglove.Grid"
    times = [r.t for r in mission["recording"].topic(topics.SEEN_MAP)]
    sim_time = mission["episode"].summary["sim_time_s"]
    # Once a robot second while the run ticks, and once more at the end (after the driver's settle).
    assert len(times) == math.floor(sim_time - 0.1 + 1e-9) + 2
    assert all(b - a == pytest.approx(1.0) for a, b in zip(times[:-2], times[1:-1]))
    assert times[-1] == pytest.approx(sim_time + 0.5)


def test_the_last_grid_is_the_final_map(mission):
    final = mission["final"]
    t, last = seen_grids(mission["recording"])[-1]
    assert last.origin == pytest.approx(final.origin) and last.resolution == final.resolution
    assert last.state.shape == final.state.shape
    assert np.array_equal(last.seen, final.seen)
    assert np.array_equal(last.state, final.state)
    assert {int(v) for v in np.unique(last.state)} == {UNKNOWN, FREE, SEEN, OCCUPIED}


def test_the_grid_is_laid_out_as_foxglove_reads_it(mission):
    """Read as Foxglove's Grid schema says (rows along y, cells along x, pose at cell (0, 0)'s
    corner), not through this project's own decoder."""
    record = mission["recording"].topic(topics.SEEN_MAP)[-1]
    message, final = record.data, mission["final"]
    assert message.frame_id == topics.WORLD_FRAME
    assert (message.pose.position.x, message.pose.position.y) == pytest.approx(final.origin)
    assert message.cell_size.x == message.cell_size.y == pytest.approx(final.resolution)
    assert message.column_count == final.state.shape[0]
    offsets = {f.name: f.offset for f in message.fields}
    assert {"state", "seen", "red", "green", "blue", "alpha"} <= set(offsets)
    data = bytes(message.data)
    rng = np.random.default_rng(0)
    for ix, iy in zip(rng.integers(0, final.state.shape[0], 200), rng.integers(0, final.state.shape[1], 200)):
        at = iy * message.row_stride + ix * message.cell_stride
        assert data[at + offsets["state"]] == final.state[ix, iy]
        assert data[at + offsets["seen"]] == final.seen[ix, iy]
        assert (data[at + offsets["alpha"]] == 0) == (final.state[ix, iy] == UNKNOWN)


def _clear_cells(grid: SeenGrid, state: int, avoid: list[tuple[float, float]], scenario: Any,
                 count: int = 25) -> list[tuple[float, float]]:
    """World centres of up to ``count`` cells of ``state`` whose 5x5 neighbourhood holds the same
    state, on the arena's open floor and away from ``avoid`` (where the path and markers are drawn)."""
    same = grid.state == state
    core = same.copy()
    for dx in range(-2, 3):
        for dy in range(-2, 3):
            core &= np.roll(np.roll(same, dx, axis=0), dy, axis=1)
    ix, iy = np.nonzero(core)
    x = grid.origin[0] + (ix + 0.5) * grid.resolution
    y = grid.origin[1] + (iy + 0.5) * grid.resolution
    arena = scenario.arena
    keep = (np.abs(x) < arena[0] / 2 - 0.3) & (np.abs(y) < arena[1] / 2 - 0.3) & (y < arena[1] / 2 - 0.8)
    for o in scenario.obstacles:  # drawn in their own colour, under the map
        keep &= (np.abs(x - o.x) > o.size[0] / 2 + 0.1) | (np.abs(y - o.y) > o.size[1] / 2 + 0.1)
    points = np.asarray(avoid, dtype=float)
    far = np.hypot(x[:, None] - points[None, :, 0], y[:, None] - points[None, :, 1]).min(axis=1) > 0.45
    x, y = x[keep & far], y[keep & far]
    pick = np.random.default_rng(1).choice(x.size, size=min(count, x.size), replace=False)
    return [(float(x[i]), float(y[i])) for i in sorted(pick)]


def test_the_picture_tints_what_was_seen_and_only_that(mission):
    episode, final, picture = mission["episode"], mission["final"], mission["picture"]
    scenario = episode.scenario
    view = Projection(scenario.arena, 60)
    assert picture.shape[0] > view.size[0], "a legend line under the arena"
    avoid = [p[:2] for p in trace_poses(episode.result.trace)] + [(o.x, o.y) for o in scenario.objects]
    if mission["next_view"] is not None:
        avoid += list(mission["next_view"].waypoints)
    seen_colour = tinted(FLOOR, SEEN)
    seen_cells = _clear_cells(final, SEEN, avoid, scenario)
    assert len(seen_cells) >= 20
    for x, y in seen_cells:
        u, v = view.px(x, y)
        assert tuple(picture[v, u]) == tuple(seen_colour), (x, y)
    for state, colour in ((FREE, tinted(FLOOR, FREE)), (UNKNOWN, np.array(FLOOR, np.uint8))):
        cells = _clear_cells(final, state, avoid, scenario)
        if state == UNKNOWN and not cells:
            continue  # the search may have seen the whole arena from where it went: nothing unknown to sample
        assert len(cells) >= 5, state
        for x, y in cells:
            u, v = view.px(x, y)
            assert tuple(picture[v, u]) == tuple(colour) != tuple(seen_colour), (state, x, y)


def test_a_picture_of_a_run_without_a_map_draws_none(mission):
    picture = path_picture(mission["episode"])  # the blackboard is clear: no /seen_map
    assert picture.shape[0] == Projection(mission["episode"].scenario.arena, 60).size[0]
    assert not (picture == tinted(FLOOR, SEEN)).all(axis=2).any()


def test_the_movie_inset_shows_the_map_of_its_moment(mission):
    recording = mission["recording"]
    inset = TopDown.of(recording)
    grids = seen_grids(recording)
    seen_colour = tinted(FLOOR, SEEN)
    before = inset.draw([], grids[0][0] - 0.05)
    early, late = inset.draw([], grids[1][0]), inset.draw([], grids[-1][0])
    counts = [int((image == seen_colour).all(axis=2).sum()) for image in (before, early, late)]
    assert counts[0] == 0 and 0 < counts[1] and counts[2] > 3 * counts[1], counts
    # The tinted pixels are where that moment's grid says seen.
    rows, cols = np.mgrid[0:late.shape[0], 0:late.shape[1]]
    x, y = inset.world_of(cols + 0.5, rows + 0.5)
    said_seen = grids[-1][1].state_at(x, y) == SEEN
    drawn_seen = (late == seen_colour).all(axis=2)
    assert (drawn_seen & ~said_seen).sum() == 0
    assert drawn_seen.sum() > 0.9 * said_seen.sum()


def _constructed_map() -> SeenMap:
    seen_map = SeenMap(resolution_m=0.25, initial_size_m=3.0)
    seen_map._start(0.0, 0.0)
    seen_map.logodds = np.zeros((12, 7), dtype=np.float32)  # sides that differ: a transposition shows
    seen_map.seen = np.zeros((12, 7), dtype=bool)
    seen_map.logodds[2:6, 1:4] = -2.0        # free
    seen_map.seen[3:5, 1:3] = True           # ... part of it seen
    seen_map.logodds[9, 0:7] = 3.0           # a wall
    seen_map.seen[9, 2] = True               # whose face was seen at one cell
    seen_map.seen[0, 6] = True               # seen, occupancy unknown
    return seen_map


def test_cell_states_and_the_grid_round_trip():
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    seen_map = _constructed_map()
    grid = SeenGrid.from_map(seen_map)
    assert grid.state[2, 1] == FREE and grid.state[3, 1] == SEEN and grid.state[9, 2] == OCCUPIED
    assert grid.state[0, 6] == SEEN and grid.state[11, 6] == UNKNOWN
    message = seen_grid.to_message(grid, 12.5)
    # Decoded the way the reader decodes a file's message: with the schema's own descriptors.
    schema = message.get_schema()
    pool = descriptor_pool.DescriptorPool()
    for proto in descriptor_pb2.FileDescriptorSet.FromString(schema.data).file:
        pool.Add(proto)
    decoded = message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name)).FromString(message.encode())
    back = seen_grid.from_message(decoded)
    assert back.origin == pytest.approx(grid.origin) and back.resolution == 0.25
    assert np.array_equal(back.state, grid.state) and np.array_equal(back.seen, seen_map.seen)
    assert decoded.column_count == 12 and decoded.row_stride == 12 * decoded.cell_stride
    assert seen_grid.SeenGrid.from_map(SeenMap()) is None  # no frame yet: nothing to draw or record
    decoded.cell_stride = 1  # narrower than its fields
    with pytest.raises(SeenGridError):
        seen_grid.from_message(decoded)


def test_a_grid_that_is_not_ours_is_a_clear_error(mission):
    recording = mission["recording"]
    first = recording.topic(topics.SEEN_MAP)[0]
    message = type(first.data)()
    message.CopyFrom(first.data)  # the module's recording is left as it was
    message.ClearField("fields")
    bad = Recording(recording.path, messages={topics.SEEN_MAP: [Record(topics.SEEN_MAP, first.log_time, message)]})
    with pytest.raises(RecordingFileError, match="no uint8 'state' field"):
        seen_grids(bad)
