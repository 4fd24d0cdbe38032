"""One short run written as a ROS 2 bag (``treehound run --bag``), for every test that needs a bag.

The run goes through the command line, and the same run goes once more through
``sim.episode.run_episode`` without the bag, watched by an observer that keeps what the run
itself saw on every tick (robot time, depth, camera pose, the goal's position) and a colour
frame rendered beside the run's every ``COLOUR_EVERY`` ticks (as the recorder does), so the
tests can hold the bag against the frames it was written from.
"""

from __future__ import annotations

import atexit
import contextlib
import functools
import io
import json
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

#: The truth detector: the run renders segmentation and depth, the bag renders colour beside it.
RUN_ARGS = ["run", "--scenario", "ball_in_view", "--detector", "truth"]
COLOUR_EVERY = 10


@dataclass
class Seen:
    """What the run without the bag saw, tick by tick."""

    times: list = field(default_factory=list)
    depth: list = field(default_factory=list)
    camera: list = field(default_factory=list)
    goal: list = field(default_factory=list)
    rgb: dict = field(default_factory=dict)


@dataclass(frozen=True)
class BaggedRun:
    path: Path
    summary: dict        # the --bag run's JSON summary
    plain_summary: dict  # the same run without --bag
    trace: list
    seen: Seen
    intrinsics: Any


def cli(args: list[str]) -> tuple[int, str]:
    """``treehound ARGS`` in this process: (exit status, stdout)."""
    from treehound.cli import main

    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        status = main(args)
    return status, out.getvalue()


def _watched_run() -> tuple[Any, Seen]:
    from sim.episode import run_episode
    from sim.robot import SimRobot

    seen, holder = Seen(), {}

    def factory(scenario: Any, seed: int) -> SimRobot:
        holder["robot"] = SimRobot(scenario, seed=seed)
        return holder["robot"]

    def on_tick(tick: int, root: Any) -> None:
        robot = holder["robot"]
        frame = robot.rendered_channels()
        observation = robot.observe()  # the tree's own observation of this step: nothing renders
        seen.times.append(robot.now())
        seen.depth.append(frame["depth"].copy())
        seen.camera.append(observation.camera_pose)
        seen.goal.append(robot.object_position(robot.scenario.goal_object.name))
        if tick % COLOUR_EVERY == 1:
            counted = robot.camera.frames
            seen.rgb[len(seen.times) - 1] = robot.camera.render_rgbd(robot.data)[0]
            robot.camera.frames = counted

    episode = run_episode("ball_in_view", detector="truth", on_tick=on_tick, robot_factory=factory)
    return episode, seen


@functools.lru_cache(maxsize=1)
def bagged_run() -> BaggedRun:
    folder = Path(tempfile.mkdtemp(prefix="treehound-bag-"))
    atexit.register(shutil.rmtree, folder, True)
    path = folder / "run.mcap"
    status, printed = cli(RUN_ARGS + ["--quiet", "--json", "--bag", str(path)])
    assert status == 0, printed
    episode, seen = _watched_run()
    return BaggedRun(path, json.loads(printed.strip().splitlines()[-1]), episode.summary, episode.result.trace,
                     seen, episode.robot.intrinsics)
