"""Benchmark of the simulation loop for the default scenario: prints figures, asserts nothing.

Figures (medians over repeats, measured side by side in one run):
    * physics steps per second (the base driving, no rendering);
    * rendered frames per second at 320x240: colour+depth pass, segmentation+depth pass;
    * the mission tree's tick overhead, microseconds: a tick's wall time minus the time spent
      inside the detector (which includes the lazy render), i.e. the cost of the tree itself,
      obstacle clearance included, in a scenario that drives (servo) and in one that detours;
    * the same overhead on the ticks that servo (the servo leaf ran: tracker, PD law,
      obstacle clearance), and where those ticks go: each leaf's own wall time, median over
      the ticks it ran in (the detector's leaf includes the detector and the lazy render),
      from separate runs, because timing every leaf adds its own cost to the tick;
    * beside it, a bare py_trees tree of the same shape (same composites, decorators and
      parallel policies; every leaf a trivial behaviour): what py_trees itself costs;
    * the real-time factor of whole missions (simulated seconds per wall second).

Run: ``nice -n 10 .venv/bin/python bench/bench_sim.py [--scenario NAME] [--repeats N]``
"""

from __future__ import annotations

import argparse
import statistics
import time

import py_trees

import sim  # noqa: F401  (headless GL)
from perception.types import Twist
from sim.episode import run_episode
from sim.robot import SimRobot
from sim.scenarios import get_scenario
from sim.truth_detector import GroundTruthDetector


class TimedDetector:
    """Wraps a detector and accumulates the wall time spent in it."""

    def __init__(self, inner) -> None:
        self.inner = inner
        self.class_names = inner.class_names
        self.spent = 0.0

    def detect(self, image):
        start = time.perf_counter()
        try:
            return self.inner.detect(image)
        finally:
            self.spent += time.perf_counter() - start

    def detect_observation(self, observation):
        start = time.perf_counter()
        try:
            return self.inner.detect_observation(observation)
        finally:
            self.spent += time.perf_counter() - start


def physics_rate(scenario, seconds: float = 20.0) -> float:
    with SimRobot(scenario) as robot:
        robot.command(Twist(0.3, 0.4))
        start = time.perf_counter()
        robot.step(seconds)
        return robot.steps / (time.perf_counter() - start)


def render_rates(scenario, frames: int = 300) -> tuple[float, float]:
    with SimRobot(scenario) as robot:
        start = time.perf_counter()
        for _ in range(frames):
            robot.camera.render_rgbd(robot.data)
        rgbd = frames / (time.perf_counter() - start)
        start = time.perf_counter()
        for _ in range(frames):
            robot.camera.render_segmentation_depth(robot.data)
        seg = frames / (time.perf_counter() - start)
        return rgbd, seg


class TickTimes:
    """Per-tick figures of one mission run: overheads, servo ticks, each leaf's wall time."""

    def __init__(self) -> None:
        self.overheads: list[float] = []
        self.servo_overheads: list[float] = []
        self.leaves: dict[str, list[float]] = {}


def tick_overheads(scenario_name: str, seed: int = 0, times: TickTimes | None = None,
                   per_leaf: bool = False) -> list[float]:
    """The mission tree's per-tick overhead (us) in ``scenario_name``; with ``times``, also
    the servo ticks' overheads gathered into it, and with ``per_leaf`` each leaf's own wall
    time (each leaf's ``update`` is then wrapped in a timer, which adds its own cost to the
    tick: the headline figures come from runs without it)."""
    from sim.episode import arena_vantage_points
    from trees.driver import run_tree
    from trees.missions import find_object

    scenario = get_scenario(scenario_name)
    times = times if times is not None else TickTimes()
    start_count = len(times.overheads)
    this_tick: dict[str, float] = {}
    with SimRobot(scenario, seed=seed) as robot:
        detector = TimedDetector(GroundTruthDetector(robot, seed=seed))
        root = find_object(robot, detector, vantage_points=arena_vantage_points(scenario)).root
        servo_leaves = {id(n) for n in root.iterate() if type(n).__name__ == "ServoToTarget"}
        servo_ran: list[bool] = [False]
        for node in root.iterate():
            if node.children:
                continue
            if not per_leaf:
                if id(node) in servo_leaves:
                    update = node.update

                    def noted_update(update=update):
                        servo_ran[0] = True
                        return update()

                    node.update = noted_update  # type: ignore[method-assign]
                continue
            update, label = node.update, type(node).__name__

            def timed_update(update=update, label=label):
                begin = time.perf_counter()
                try:
                    return update()
                finally:
                    this_tick[label] = this_tick.get(label, 0.0) + (time.perf_counter() - begin) * 1e6

            node.update = timed_update  # type: ignore[method-assign]
        original = root.tick_once

        def timed_tick() -> None:
            this_tick.clear()
            servo_ran[0] = False
            before = detector.spent
            start = time.perf_counter()
            original()
            overhead = (time.perf_counter() - start - (detector.spent - before)) * 1e6
            times.overheads.append(overhead)
            if servo_ran[0] or "ServoToTarget" in this_tick:
                times.servo_overheads.append(overhead)
            for label, spent in this_tick.items():
                times.leaves.setdefault(label, []).append(spent)

        root.tick_once = timed_tick  # type: ignore[method-assign]
        run_tree(root, robot, time_limit_s=scenario.time_limit_s)
    return times.overheads[start_count:]


def bare_copy(node: py_trees.behaviour.Behaviour) -> py_trees.behaviour.Behaviour:
    """A tree of the same shape as ``node`` whose leaves do nothing (RUNNING) and whose
    decorators pass through: the baseline of what ticking that shape costs in py_trees."""
    if isinstance(node, py_trees.composites.Parallel):
        policy = node.policy
        if isinstance(policy, py_trees.common.ParallelPolicy.SuccessOnSelected):
            # Selected children are matched by identity: point the policy at the copies.
            children = [bare_copy(c) for c in node.children]
            chosen = [children[node.children.index(c)] for c in policy.children]
            policy = py_trees.common.ParallelPolicy.SuccessOnSelected(children=chosen,
                                                                      synchronise=policy.synchronise)
            return py_trees.composites.Parallel(name=node.name, policy=policy, children=children)
        return py_trees.composites.Parallel(name=node.name, policy=type(policy)(synchronise=policy.synchronise),
                                            children=[bare_copy(c) for c in node.children])
    if isinstance(node, py_trees.composites.Composite):
        return type(node)(name=node.name, memory=node.memory, children=[bare_copy(c) for c in node.children])
    if isinstance(node, py_trees.decorators.Decorator):
        return py_trees.decorators.PassThrough(name=node.name, child=bare_copy(node.decorated))
    return py_trees.behaviours.Running(name=node.name)


def bare_tick_times(scenario_name: str, ticks: int = 2000) -> tuple[int, list[float]]:
    """Node count and per-tick microseconds of a bare tree shaped like the mission's."""
    from sim.episode import arena_vantage_points
    from trees.missions import find_object

    scenario = get_scenario(scenario_name)
    with SimRobot(scenario) as robot:
        mission = find_object(robot, GroundTruthDetector(robot), vantage_points=arena_vantage_points(scenario))
        root = bare_copy(mission.root)
    nodes = sum(1 for _ in root.iterate())
    root.setup_with_descendants()
    times = []
    for _ in range(ticks):
        start = time.perf_counter()
        root.tick_once()
        times.append((time.perf_counter() - start) * 1e6)
    return nodes, times


def describe_us(values: list[float]) -> str:
    values = sorted(values)
    return (f"median {statistics.median(values):10.1f}   p95 {values[int(0.95 * (len(values) - 1))]:.1f}   "
            f"n={len(values)}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="ball_behind_robot")
    parser.add_argument("--repeats", type=int, default=3)
    ns = parser.parse_args()
    scenario = get_scenario(ns.scenario)

    steps = [physics_rate(scenario) for _ in range(ns.repeats)]
    renders = [render_rates(scenario) for _ in range(ns.repeats)]
    overheads, detours, bare = [], [], []
    servo, breakdown = TickTimes(), TickTimes()
    for _ in range(ns.repeats):
        overheads.extend(tick_overheads(ns.scenario, times=servo))
        detours.extend(tick_overheads("ball_behind_obstacle"))
        nodes, times = bare_tick_times(ns.scenario)
        bare.extend(times)
        tick_overheads(ns.scenario, times=breakdown, per_leaf=True)
    rtfs, walls = [], []
    for _ in range(ns.repeats):
        ep = run_episode(ns.scenario, detector="truth")
        rtfs.append(ep.summary["sim_time_s"] / ep.summary["wall_s"])
        walls.append(ep.summary["wall_s"])
    extra_rtf = []
    for name in ("ball_behind_obstacle", "no_ball"):
        ep = run_episode(name, detector="truth")
        extra_rtf.append((name, ep.summary["sim_time_s"], ep.summary["sim_time_s"] / ep.summary["wall_s"]))

    print(f"scenario: {ns.scenario}   repeats: {ns.repeats}")
    print(f"physics steps/s (dt=5 ms)           median {statistics.median(steps):10.0f}")
    print(f"frames/s 320x240 colour+depth       median {statistics.median(r[0] for r in renders):10.1f}")
    print(f"frames/s 320x240 segmentation+depth median {statistics.median(r[1] for r in renders):10.1f}")
    print(f"tree tick overhead (us), {ns.scenario:18s} {describe_us(overheads)}")
    print(f"  servo ticks only (us), {ns.scenario:18s} {describe_us(servo.servo_overheads)}")
    print(f"tree tick overhead (us), ball_behind_obstacle {describe_us(detours)}")
    print(f"bare py_trees tree, same {nodes} nodes (us)  {describe_us(bare)}")
    print(f"mission tick / bare tick (medians)   {statistics.median(overheads) / statistics.median(bare):10.1f}x")
    print(f"where a tick goes, {ns.scenario} (separate runs with every leaf timed; those timers make the tick "
          f"{statistics.median(breakdown.overheads):.1f} us; each leaf's own wall us, median over the ticks it ran):")
    for label, spent in sorted(breakdown.leaves.items(), key=lambda item: -statistics.median(item[1])):
        note = "  (detector and lazy render included)" if label == "Detect" else ""
        print(f"  {label:24s} {describe_us(spent)}{note}")
    print(f"mission real-time factor (truth)    median {statistics.median(rtfs):10.1f}x  "
          f"(wall {statistics.median(walls):.2f} s per mission)")
    for name, sim_s, rtf in extra_rtf:
        print(f"  {name:24s} {sim_s:6.1f} s sim   {rtf:6.1f}x real time")


if __name__ == "__main__":
    main()
