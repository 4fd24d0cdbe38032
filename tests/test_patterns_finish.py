"""Patterns that finish what they start: an approach held short of its target is as close as it
gets (the close-up check then gets its turn), and the VLM-only pattern asks while it turns,
needs two "no"s from distinct views to reject, and never waits where it stands."""

from __future__ import annotations


import numpy as np
import py_trees

from behaviours import keys
from behaviours.servo import BLOCKED_S, ServoToTarget
from perception.types import Box, CameraIntrinsics, Observation, Pose2D, Pose3D, TargetTrack, Twist

K = CameraIntrinsics.from_vertical_fov(320, 240, 60.0)
S = py_trees.common.Status


class HeldRobot:
    """A robot whose clock runs but whose base goes nowhere (a cup against its bumper), or moves
    ``step_m`` forward per tick of 0.1 s when told to."""

    def __init__(self, step_m: float = 0.0) -> None:
        self.t = 0.0
        self.x = 0.0
        self.step_m = step_m
        self.commands: list[Twist] = []

    def now(self) -> float:
        return self.t

    def pose(self) -> Pose2D:
        return Pose2D(self.x, 0.0, 0.0)

    def command(self, twist: Twist) -> None:
        self.commands.append(twist)

    def observe(self) -> Observation:
        return Observation(self.t, Pose3D(np.zeros(3), np.eye(3)), K, np.zeros((240, 320, 3), np.uint8),
                           np.zeros((240, 320), np.float32))


def _servo_on_held_target(robot: HeldRobot, ticks: int, range_m: float = 0.65 + 0.15, track_id: int = 1):
    py_trees.blackboard.Blackboard.storage.clear()
    servo = ServoToTarget(robot, stop_distance_m=0.65)
    servo.setup()
    writer = py_trees.blackboard.Client(name="test-writer")
    keys.register(writer, keys.TARGET_TRACK, write=True)
    keys.register(writer, keys.OBSERVATION, write=True)
    statuses = []
    for _ in range(ticks):
        robot.t += 0.1
        robot.x += robot.step_m
        writer.set(keys.OBSERVATION.name, robot.observe(), overwrite=True)
        writer.set(keys.TARGET_TRACK.name, TargetTrack(
            label="sports ball", box=Box.from_center(160, 120, 40, 40), stamp=robot.t, last_seen=robot.t, hits=9,
            image_size=(320, 240), world_point=(robot.x + range_m, 0.0, 0.1), track_id=track_id), overwrite=True)
        servo.tick_once()
        statuses.append(servo.status)
    return servo, statuses


def test_an_approach_held_short_of_its_target_is_as_close_as_it_gets():
    robot = HeldRobot()
    servo, statuses = _servo_on_held_target(robot, int(BLOCKED_S / 0.1) + 10)
    assert statuses[0] == S.RUNNING and robot.commands[0].vx > 0.0  # it tried to creep closer
    assert statuses[-1] == S.SUCCESS and "as close as it gets" in servo.feedback_message
    assert robot.commands[-1] == Twist.zero()
    first = statuses.index(S.SUCCESS)
    assert all(s == S.SUCCESS for s in statuses[first:])  # and stays so, for the verification's turn
    assert first * 0.1 >= BLOCKED_S - 0.2


def test_an_approach_that_moves_is_never_called_blocked():
    robot = HeldRobot(step_m=0.0)
    robot.step_m = 0.03  # 0.3 m/s of progress
    _, statuses = _servo_on_held_target(robot, int(BLOCKED_S / 0.1) + 10)
    assert all(s == S.RUNNING for s in statuses)


def test_a_target_far_beyond_the_stop_distance_is_never_as_close_as_it_gets():
    # Held 1 m short: that is stuck (the obstacle rule's business), not arrived.
    robot = HeldRobot()
    _, statuses = _servo_on_held_target(robot, int(BLOCKED_S / 0.1) + 10, range_m=0.65 + 1.0)
    assert all(s == S.RUNNING for s in statuses)


def _vlm_only_tree():
    from trees.patterns import build_pattern

    class StillRobot(HeldRobot):
        pass

    return build_pattern("vlm_only", StillRobot(), None, object(), "red ball", None, ())


def test_vlm_only_asks_while_it_turns_and_explores_like_the_others():
    names = [node.name for node in _vlm_only_tree().root.iterate()]
    assert "LookWait" not in names and "TurnAndLook" not in names  # no standing still to ask
    assert {"ScanUnseen", "ChooseNextView", "FollowPath", "MapSeen"} <= set(names)


def test_vlm_only_needs_two_nos_and_backs_off_for_the_second():
    from behaviours.back_off import BackOff
    from behaviours.decorators import SimTimeout
    from behaviours.verify import VerifyTarget

    root = _vlm_only_tree().root
    verifiers = [node for node in root.iterate() if isinstance(node, VerifyTarget)]
    assert verifiers and all(v.votes_to_reject == 2 for v in verifiers)
    farther = next(node for node in root.iterate() if node.name == "StepBackForAnotherView")
    assert isinstance(farther.children[0], BackOff)
    # Every look from one place is bounded on the robot clock: a close-up locate that never
    # comes back (rejected, implausible) cannot hold the robot where it stands.
    for verifier in verifiers:
        parent = verifier.parent
        while parent is not None and not isinstance(parent, SimTimeout):
            parent = parent.parent
        assert parent is not None and parent.duration_s <= 20.0


def test_a_candidate_the_vlm_cannot_make_up_its_mind_about_is_decided_within_bounded_views():
    from perception.vlm.opinions import MAX_OPINIONS, decide

    # Yes, no, yes, no ...: never two more of one than the other, so without a bound the robot
    # would back off for one more view after another.
    for n in range(1, MAX_OPINIONS):
        assert decide((n + 1) // 2, n // 2, votes=2, votes_to_reject=2) in (None, True)
    assert decide(MAX_OPINIONS // 2, MAX_OPINIONS // 2, votes=2, votes_to_reject=2) is False
    assert decide(3, 3, votes=2, votes_to_reject=2) is False and decide(2, 2, votes=2, votes_to_reject=2) is None


def _select(prefer: bool, sighting_at):
    """One frame of SelectTarget with two balls in view, 2 m ahead at y = +1 and y = -1 (the
    left one the higher score), and a VLM sighting at ``sighting_at`` (or none)."""
    from behaviours.select_target import SelectTarget
    from perception.types import Detection, VlmSighting

    py_trees.blackboard.Blackboard.storage.clear()
    leaf = SelectTarget("sports ball", prefer_sighting=prefer)
    leaf.setup()
    board = py_trees.blackboard.Client(name="test-writer")
    for key in (keys.OBSERVATION, keys.DETECTIONS, keys.VLM_SIGHTING):
        keys.register(board, key, write=True)
    # A camera at the origin looking along +x (optical z forward, x right, y down), 1 m depth.
    rotation = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    depth = np.full((240, 320), 2.0, np.float32)
    frame = Observation(1.0, Pose3D(np.array([0.0, 0.0, 0.3]), rotation), K, np.zeros((240, 320, 3), np.uint8), depth)
    left = Detection(Box.from_center(160 - 103.9, 150, 20, 20), "sports ball", 0.9)
    right = Detection(Box.from_center(160 + 103.9, 150, 20, 20), "sports ball", 0.6)
    board.set(keys.OBSERVATION.name, frame, overwrite=True)
    board.set(keys.DETECTIONS.name, (left, right), overwrite=True)
    sighting = None if sighting_at is None else VlmSighting("red ball", right.box, 1.0, world_point=sighting_at)
    board.set(keys.VLM_SIGHTING.name, sighting, overwrite=True)
    leaf.tick_once()
    return keys.peek(keys.TARGET_TRACK)


def test_parallel_takes_the_ball_the_vlm_sighted_first_and_another_when_it_sighted_none_in_view():
    near_right = (2.0, -1.0, 0.1)
    track = _select(True, near_right)
    assert track is not None and track.world_point[1] < 0.0        # the sighted one, not the higher score
    track = _select(True, (-3.0, 4.0, 0.1))
    assert track is not None and track.world_point[1] > 0.0        # no candidate near it: the best one
    assert _select(True, None) is not None                          # no sighting yet: the best one
    assert _select(False, None).world_point[1] > 0.0


def test_a_goal_in_a_list_of_points_is_the_latest():
    from behaviours.drive_to import goal_point

    assert goal_point(((1.0, 2.0, 0.1), (3.0, 4.0, 0.1))) == (3.0, 4.0)  # /verified_points
    assert goal_point(()) is None and goal_point(None) is None
    assert goal_point((5.0, 6.0)) == (5.0, 6.0)


def test_vlm_only_ends_in_front_of_the_object_it_verified_not_the_latest_sighting():
    from sim.episode import run_episode
    from treehound.evaluation.suite import load_suite

    # Hard crowded 2306: a purple ball with a yellow one 0.7 m beside it. The VLM verifies the
    # purple ball close up; its next locate answer boxes both, centred on the yellow one.
    # The mission must end within reach of the purple ball, not wherever that box pointed.
    world = next(w for w in load_suite("hard").worlds if w.id == "gen:crowded:2306")
    episode = run_episode(world.scenario, tree="trees.missions:find_object", detector="yolo-int8", vlm="sim",
                          vlm_options={"profile": "realistic"}, args={"pattern": "vlm_only"})
    summary = episode.summary
    assert summary["outcome"] == "success", summary
    assert summary["final_distance_m"] <= world.scenario.success_radius_m
    verified = keys.peek(keys.VERIFIED_POINTS)
    goal = world.scenario.goal_object
    assert verified and np.hypot(verified[-1][0] - goal.x, verified[-1][1] - goal.y) < 0.3
