"""Conversions between ROS 2 messages and perception types: round trips, and bad data refused.

Why: a message off the wire is written by code we do not control. Each conversion must give
back what was put in (to the nanosecond, the pixel, the rotation) and refuse a malformed
message with one ``ValueError`` line, never a crash and never a NaN passed on. Rotations are
checked against scipy's, an independent implementation.
"""

from __future__ import annotations

import math

import pytest

pytest.importorskip("cyclonedds")
pytest.importorskip("rosbags")

import cv2  # noqa: E402
import numpy as np  # noqa: E402
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402

from perception.types import Box, CameraIntrinsics, Detection, Pose2D, Pose3D, Twist, wrap_angle  # noqa: E402
from ros2 import convert as c  # noqa: E402
from ros2 import messages as m  # noqa: E402

NAN, INF = float("nan"), float("inf")


# --- time ----------------------------------------------------------------------------------


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 2**23 * 10**9 - 1))
def test_a_stamp_survives_seconds_to_the_nanosecond(ns):
    stamp = m.Time(sec=ns // 10**9, nanosec=ns % 10**9)
    assert c.seconds_to_stamp(c.stamp_to_seconds(stamp)) == stamp


@settings(max_examples=200, deadline=None)
@given(st.floats(0.0, 2.0**31 - 1.0))
def test_seconds_survive_a_stamp_to_the_nanosecond(seconds):
    stamp = c.seconds_to_stamp(seconds)
    assert 0 <= stamp.nanosec < 10**9
    assert abs(c.stamp_to_seconds(stamp) - seconds) <= 0.5e-9 + math.ulp(seconds)


def test_stamps_round_to_the_nearest_nanosecond_and_carry():
    assert c.seconds_to_stamp(12.345678901) == m.Time(12, 345678901)
    assert c.seconds_to_stamp(1.9999999999) == m.Time(2, 0)
    assert c.stamp_to_nanoseconds(m.Time(3, 7)) == 3_000_000_007


@pytest.mark.parametrize("seconds", [-1e-9, -5.0, NAN, INF, 2.0**31, "1.0"])
def test_seconds_that_are_no_stamp_are_refused(seconds):
    with pytest.raises(ValueError, match="stamp"):
        c.seconds_to_stamp(seconds)


@pytest.mark.parametrize("stamp", [m.Time(-1, 0), m.Time(0, 10**9), m.Time(0, -1)])
def test_malformed_stamps_are_refused(stamp):
    with pytest.raises(c.ConversionError, match="nanosec"):
        c.stamp_to_seconds(stamp)


# --- images --------------------------------------------------------------------------------


def _scene(h: int = 48, w: int = 64) -> np.ndarray:
    """A smooth RGB picture, so JPEG's error stays small; its channels differ."""
    yy, xx = np.mgrid[0:h, 0:w]
    return np.stack([xx * 255 // w, yy * 255 // h, np.full_like(xx, 40)], -1).astype(np.uint8)


def test_jpeg_round_trip_is_close_and_formatted_as_image_transport_writes_it():
    rgb = _scene()
    msg = c.encode_compressed(rgb, 2.5, "camera_optical", quality=95)
    assert msg.format == "rgb8; jpeg compressed bgr8"
    assert (msg.header.frame_id, msg.header.stamp) == ("camera_optical", m.Time(2, 500_000_000))
    assert msg.data[:2] == b"\xff\xd8"
    back = c.decode_compressed(m.CompressedImage.deserialize(msg.serialize()))
    assert back.shape == rgb.shape and back.dtype == np.uint8
    assert np.abs(back.astype(int) - rgb).mean() < 3.0


def test_png_decodes_exactly_in_either_channel_order():
    rgb = _scene()
    _, bgr_png = cv2.imencode(".png", rgb[:, :, ::-1])
    assert np.array_equal(c.decode_compressed(m.CompressedImage(format="rgb8; png compressed bgr8",
                                                                data=bgr_png.tobytes())), rgb)
    _, rgb_png = cv2.imencode(".png", rgb)  # a publisher that wrote RGB bytes into the codec
    assert np.array_equal(c.decode_compressed(m.CompressedImage(format="rgb8; png compressed rgb8",
                                                                data=rgb_png.tobytes())), rgb)


@pytest.mark.parametrize("msg, why", [
    (m.CompressedImage(format="jpeg", data=b"\xff\xd8\xff\xe0 not really a jpeg"), "does not decode"),
    (m.CompressedImage(format="jpeg", data=b""), "no data"),
    (m.CompressedImage(format="16UC1; compressedDepth png", data=b"\x00" * 20), "compressedDepth"),
])
def test_corrupt_compressed_images_are_refused(msg, why):
    with pytest.raises(c.ConversionError, match=why):
        c.decode_compressed(msg)


@pytest.mark.parametrize("rgb, quality", [
    (np.zeros((4, 4), np.uint8), 90), (np.zeros((4, 4, 3), np.float32), 90), (np.zeros((0, 4, 3), np.uint8), 90),
    (np.zeros((4, 4, 3), np.uint8), 0), (np.zeros((4, 4, 3), np.uint8), 101), (np.zeros((4, 4, 3), np.uint8), True),
])
def test_encode_compressed_refuses_what_is_not_an_rgb_image_or_a_quality(rgb, quality):
    with pytest.raises(c.ConversionError):
        c.encode_compressed(rgb, 0.0, "camera", quality=quality)


def _image(encoding: str, rows: np.ndarray, width: int, step: int, bigendian: int = 0) -> m.Image:
    return m.Image(height=rows.shape[0], width=width, encoding=encoding, is_bigendian=bigendian, step=step,
                   data=rows.tobytes())


def test_rgb8_round_trip_is_exact_and_the_array_is_ours_to_write():
    rgb = _scene()
    back = c.decode_image(m.Image.deserialize(c.encode_rgb(rgb, 1.0, "camera").serialize()))
    assert np.array_equal(back, rgb) and back.flags.writeable


def test_bgr8_and_mono8_become_rgb_and_row_padding_is_skipped():
    rgb = _scene(5, 7)
    padded = np.concatenate([rgb[:, :, ::-1].reshape(5, 21), np.full((5, 3), 99, np.uint8)], axis=1)
    assert np.array_equal(c.decode_image(_image("bgr8", padded, 7, 24)), rgb)
    gray = rgb[:, :, 0]
    mono = c.decode_image(_image("mono8", np.concatenate([gray, np.zeros((5, 1), np.uint8)], axis=1), 7, 8))
    assert mono.shape == (5, 7, 3) and all(np.array_equal(mono[:, :, i], gray) for i in range(3))


@pytest.mark.parametrize("bigendian", [0, 1])
def test_float_depth_is_read_in_either_byte_order_with_padding(bigendian):
    depth = np.linspace(0.2, 9.0, 6 * 5, dtype=np.float32).reshape(6, 5)
    depth[2, 3] = np.nan  # REP 118: no reading
    wire = depth.astype(">f4" if bigendian else "<f4").view(np.uint8).reshape(6, 20)
    rows = np.concatenate([wire, np.zeros((6, 4), np.uint8)], axis=1)
    back = c.decode_image(_image("32FC1", rows, 5, 24, bigendian))
    assert back.dtype == np.float32 and np.array_equal(back, depth, equal_nan=True)


@pytest.mark.parametrize("bigendian", [0, 1])
def test_millimetre_depth_becomes_metres_and_zero_becomes_no_reading(bigendian):
    mm = np.array([[0, 1500, 65535], [250, 1, 0]], dtype=np.uint16)
    rows = mm.astype(">u2" if bigendian else "<u2").view(np.uint8).reshape(2, 6)
    back = c.decode_image(_image("16UC1", rows, 3, 6, bigendian))
    expected = np.array([[NAN, 1.5, 65.535], [0.25, 0.001, NAN]], dtype=np.float32)
    assert back.dtype == np.float32 and np.allclose(back, expected, equal_nan=True, rtol=0, atol=1e-6)


def test_depth_round_trip_is_exact():
    depth = np.random.default_rng(3).uniform(0.3, 8.0, (12, 16)).astype(np.float32)
    msg = c.encode_depth(depth, 4.0, "camera_optical")
    assert (msg.encoding, msg.step, msg.is_bigendian) == ("32FC1", 64, 0)
    assert np.array_equal(c.decode_image(m.Image.deserialize(msg.serialize())), depth)


@pytest.mark.parametrize("msg, why", [
    (m.Image(height=2, width=2, encoding="rgb8", step=6, data=b"\x00" * 11), "expected step"),
    (m.Image(height=2, width=2, encoding="rgb8", step=6, data=b"\x00" * 13), "expected step"),
    (m.Image(height=2, width=2, encoding="32FC1", step=6, data=b"\x00" * 12), "shorter than a row"),
    (m.Image(height=0, width=2, encoding="mono8", step=2, data=b""), "empty"),
    (m.Image(height=2, width=2, encoding="yuv422", step=4, data=b"\x00" * 8), "not one of"),
    (m.Image(height=2, width=2, encoding="mono16", step=4, data=b"\x00" * 8), "not one of"),
])
def test_images_of_the_wrong_size_or_encoding_are_refused(msg, why):
    with pytest.raises(c.ConversionError, match=why):
        c.decode_image(msg)


@pytest.mark.parametrize("bad", [np.zeros((3, 4), np.uint16), np.zeros((3, 4, 1), np.float32), np.zeros((0, 4))])
def test_encode_depth_refuses_what_is_not_a_float_depth_image(bad):
    with pytest.raises(c.ConversionError, match="depth"):
        c.encode_depth(bad, 0.0, "camera")


# --- camera info ---------------------------------------------------------------------------


def test_intrinsics_round_trip_through_camera_info():
    intr = CameraIntrinsics(640, 480, 525.0, 520.5, 319.5, 239.5)
    info = m.CameraInfo.deserialize(c.camera_info_from_intrinsics(intr, 1.0, "camera_optical").serialize())
    assert (info.distortion_model, info.d) == ("plumb_bob", [0.0] * 5)
    assert info.k == [525.0, 0.0, 319.5, 0.0, 520.5, 239.5, 0.0, 0.0, 1.0]
    assert info.p == [525.0, 0.0, 319.5, 0.0, 0.0, 520.5, 239.5, 0.0, 0.0, 0.0, 1.0, 0.0]
    assert c.intrinsics_from_camera_info(info) == intr


def test_binning_and_a_region_of_interest_describe_the_image_published():
    info = c.camera_info_from_intrinsics(CameraIntrinsics(1400, 1050, 1000.0, 1000.0, 700.0, 525.0), 0.0, "c")
    info.binning_x = info.binning_y = 2
    assert c.intrinsics_from_camera_info(info) == CameraIntrinsics(700, 525, 500.0, 500.0, 350.0, 262.5)
    info.binning_x = info.binning_y = 0
    info.roi = m.RegionOfInterest(x_offset=100, y_offset=50, width=800, height=600)
    assert c.intrinsics_from_camera_info(info) == CameraIntrinsics(800, 600, 1000.0, 1000.0, 600.0, 475.0)


@pytest.mark.parametrize("k, size, why", [
    ([0.0, 0, 320, 0, 500, 240, 0, 0, 1], (640, 480), "focal"),
    ([500.0, 0, 320, 0, -1, 240, 0, 0, 1], (640, 480), "focal"),
    ([NAN, 0, 320, 0, 500, 240, 0, 0, 1], (640, 480), "finite"),
    ([500.0, 0, INF, 0, 500, 240, 0, 0, 1], (640, 480), "finite"),
    ([500.0, 0, 320, 0, 500, 240, 0, 0, 1], (0, 480), "size"),
])
def test_camera_info_without_usable_intrinsics_is_refused(k, size, why):
    info = m.CameraInfo(width=size[0], height=size[1], k=[float(v) for v in k])
    with pytest.raises(c.ConversionError, match=why):
        c.intrinsics_from_camera_info(info)


# --- rotations, checked against scipy ------------------------------------------------------

quaternions = st.tuples(*[st.floats(-1.0, 1.0)] * 4).filter(lambda q: math.hypot(*q) > 1e-3)


@settings(max_examples=150, deadline=None)
@given(quaternions)
def test_rotations_agree_with_scipy_and_come_back_as_the_same_quaternion(q):
    msg = m.Quaternion(*q)
    rotation = c.rotation_from_quaternion(msg)
    expected = Rotation.from_quat(q).as_matrix()
    assert np.allclose(rotation, expected, atol=1e-9)
    back = np.array([*vars(c.quaternion_from_rotation(rotation)).values()])
    unit = np.array(q) / np.linalg.norm(q)
    assert back[3] >= 0 and (np.allclose(back, unit, atol=1e-7) or np.allclose(back, -unit, atol=1e-7))
    if math.hypot(expected[0, 0], expected[1, 0]) > 1e-3:  # else the heading of x is undefined
        heading = math.atan2(expected[1, 0], expected[0, 0])
        assert abs(wrap_angle(c.yaw_from_quaternion(msg) - heading)) < 1e-6


@settings(max_examples=100, deadline=None)
@given(st.floats(-math.pi + 1e-9, math.pi))
def test_yaw_comes_back_from_its_quaternion(yaw):
    q = c.quaternion_from_yaw(yaw)
    assert math.isclose(c.yaw_from_quaternion(q), yaw, abs_tol=1e-12)
    assert np.allclose(c.rotation_from_quaternion(q) @ [1.0, 0.0, 0.0], [math.cos(yaw), math.sin(yaw), 0.0])


@pytest.mark.parametrize("q", [m.Quaternion(0, 0, 0, 0), m.Quaternion(NAN, 0, 0, 1), m.Quaternion(0, 0, INF, 1)])
def test_a_quaternion_without_a_direction_is_refused(q):
    for convert in (c.rotation_from_quaternion, c.yaw_from_quaternion):
        with pytest.raises(c.ConversionError, match="quaternion"):
            convert(q)


@pytest.mark.parametrize("matrix", [np.diag([1.0, 1.0, -1.0]), 2 * np.eye(3), np.eye(4), np.full((3, 3), NAN)])
def test_a_matrix_that_is_not_a_rotation_is_refused(matrix):
    with pytest.raises(c.ConversionError, match="rotation"):
        c.quaternion_from_rotation(matrix)


# --- odometry, transforms, twist -----------------------------------------------------------


def test_odometry_round_trip_and_frames():
    msg = c.odometry_message(Pose2D(1.5, -2.0, 2.5), Twist(0.3, -0.4), 7.25)
    back = m.Odometry.deserialize(msg.serialize())
    assert (back.header.frame_id, back.child_frame_id, back.pose.pose.position.z) == ("odom", "base_link", 0.0)
    pose = c.pose2d_from_odometry(back)
    assert (pose.x, pose.y) == (1.5, -2.0) and math.isclose(pose.yaw, 2.5, abs_tol=1e-12)
    assert c.velocity_from_odometry(back) == Twist(0.3, -0.4)


def test_odometry_that_is_not_finite_is_refused():
    msg = c.odometry_message(Pose2D(0, 0, 0), Twist(), 0.0)
    msg.twist.twist.angular.z = INF
    with pytest.raises(c.ConversionError, match="twist"):
        c.velocity_from_odometry(msg)
    msg.pose.pose.position.x = NAN
    with pytest.raises(c.ConversionError, match="position"):
        c.pose2d_from_odometry(msg)
    msg.pose.pose.position.x = 0.0
    msg.pose.pose.orientation = m.Quaternion(0, 0, 0, 0)
    with pytest.raises(c.ConversionError, match="quaternion"):
        c.pose2d_from_odometry(msg)


def _pose(rotvec, position) -> Pose3D:
    return Pose3D(np.array(position, dtype=float), Rotation.from_rotvec(rotvec).as_matrix())


def test_a_transform_round_trips_and_composes_as_frames_do():
    camera_on_base = _pose([-1.2, 0.0, -1.57], [0.1, 0.0, 0.3])
    msg = m.TransformStamped.deserialize(c.transform_stamped(camera_on_base, 3.0, "base_link", "camera").serialize())
    assert (msg.header.frame_id, msg.child_frame_id) == ("base_link", "camera")
    back = c.pose3d_from_transform(msg.transform)
    assert np.allclose(back.position, camera_on_base.position) and np.allclose(back.rotation, camera_on_base.rotation)
    base_in_world = _pose([0.0, 0.0, 0.7], [2.0, 1.0, 0.0])
    camera_in_world = c.compose(base_in_world, camera_on_base)
    point = np.array([0.3, -0.2, 2.0])
    assert np.allclose(camera_in_world.transform(point), base_in_world.transform(camera_on_base.transform(point)))


def test_a_transform_that_places_nothing_is_refused():
    with pytest.raises(c.ConversionError, match="position"):
        c.transform_stamped(_pose([0, 0, 0], [NAN, 0, 0]), 0.0, "base_link", "camera")
    with pytest.raises(c.ConversionError, match="child"):
        c.transform_stamped(_pose([0, 0, 0], [0, 0, 0]), 0.0, "base_link", "")
    with pytest.raises(c.ConversionError, match="translation"):
        c.pose3d_from_transform(m.Transform(translation=m.Vector3(x=INF)))


def test_twist_round_trip_and_non_finite_refused_both_ways():
    msg = c.twist_message(Twist(0.25, -0.5))
    assert (msg.linear.x, msg.linear.y, msg.angular.z) == (0.25, 0.0, -0.5)
    assert c.twist_from_message(m.Twist.deserialize(msg.serialize())) == Twist(0.25, -0.5)
    with pytest.raises(c.ConversionError, match="twist"):
        c.twist_message(Twist(NAN, 0.0))
    with pytest.raises(c.ConversionError, match="twist"):
        c.twist_from_message(m.Twist(linear=m.Vector3(x=INF)))


def test_point_stamped_and_its_refusals():
    msg = c.point_stamped((1.0, 2.0, 0.1), 5.5, "odom")
    assert (msg.point, msg.header.frame_id) == (m.Point(1.0, 2.0, 0.1), "odom")
    for bad in [(1.0, NAN, 0.0), (1.0, 2.0)]:
        with pytest.raises(c.ConversionError, match="point"):
            c.point_stamped(bad, 0.0, "odom")


# --- detections ----------------------------------------------------------------------------


def _det(cx, cy, w, h, class_id="sports ball", score=0.9, theta=0.0, more=()):
    results = [m.ObjectHypothesisWithPose(hypothesis=m.ObjectHypothesis(class_id=class_id, score=score))]
    results += [m.ObjectHypothesisWithPose(hypothesis=m.ObjectHypothesis(class_id=k, score=s)) for k, s in more]
    return m.Detection2D(results=results, bbox=m.BoundingBox2D(
        center=m.Pose2D(position=m.Point2D(x=cx, y=cy), theta=theta), size_x=w, size_y=h))


def test_detections_round_trip_through_the_message():
    dets = [Detection(Box(10.0, 20.0, 50.0, 60.0), "sports ball", 0.875, source="yolo", object_id="ball_1"),
            Detection(Box(0.0, 0.0, 640.0, 480.0), "chair", 0.5)]
    msg = m.Detection2DArray.deserialize(c.detections_message(dets, 1.5, "camera_optical").serialize())
    assert msg.header.stamp == m.Time(1, 500_000_000) and msg.detections[0].bbox.center.position == m.Point2D(30.0, 40.0)
    decoded = c.detections_from_message(msg, (640, 480), source="yolo")
    assert decoded.dropped == 0 and [d.box for d in decoded.detections] == [d.box for d in dets]
    assert [(d.label, d.score, d.object_id) for d in decoded.detections] == [("sports ball", 0.875, "ball_1"),
                                                                             ("chair", 0.5, "")]


def test_class_indices_are_looked_up_and_the_best_hypothesis_is_taken():
    msg = m.Detection2DArray(detections=[_det(100, 100, 20, 20, "32", 0.4, more=[("0", 0.8)]),
                                         _det(200, 100, 20, 20, "56", 0.7), _det(300, 100, 20, 20, "7", 0.7)])
    names = ["person"] + [f"class{i}" for i in range(1, 80)]
    decoded = c.detections_from_message(msg, (640, 480), labels=names)
    assert [d.label for d in decoded.detections] == ["person", "class56", "class7"]
    by_map = c.detections_from_message(msg, (640, 480), labels={0: "person", 56: "chair"})
    assert [d.label for d in by_map.detections] == ["person", "chair"]
    assert by_map.dropped == 1 and "not in the labels" in by_map.reasons[0]
    assert [d.label for d in c.detections_from_message(msg, (640, 480)).detections] == ["0", "56", "7"]


def test_boxes_are_clipped_to_the_image_and_a_rotated_box_is_enclosed():
    msg = m.Detection2DArray(detections=[_det(630, 5, 40, 20), _det(100, 100, 40, 10, theta=math.pi / 2)])
    boxes = [d.box for d in c.detections_from_message(msg, (640, 480)).detections]
    assert boxes[0] == Box(610.0, 0.0, 640.0, 15.0)
    assert all(math.isclose(a, b, abs_tol=1e-9) for a, b in zip(vars(boxes[1]).values(), (95, 80, 105, 120)))


def test_bad_detections_are_dropped_and_counted_and_the_good_ones_kept():
    msg = m.Detection2DArray(detections=[
        _det(100, 100, 20, 20, score=1.5), _det(100, 100, 20, 20, score=NAN), _det(100, 100, 20, 20, score=-0.1),
        _det(NAN, 100, 20, 20), _det(100, 100, INF, 20), _det(100, 100, -5, 20), _det(100, 100, 20, 20, theta=NAN),
        _det(-100, -100, 20, 20), _det(100, 100, 0, 20), _det(100, 100, 20, 20, class_id=""),
        m.Detection2D(bbox=m.BoundingBox2D(size_x=5, size_y=5)),
        _det(100, 100, 20, 20, score=0.6)])
    decoded = c.detections_from_message(msg, (640, 480))
    assert len(decoded.detections) == 1 and decoded.detections[0].score == 0.6
    assert decoded.dropped == 11 == len(decoded.reasons)
    assert all(math.isfinite(v) for v in vars(decoded.detections[0].box).values())


@pytest.mark.parametrize("size", [(0, 480), (640,), (640.0, 480), (-1, 5)])
def test_an_image_size_that_is_no_size_is_refused(size):
    with pytest.raises(c.ConversionError, match="image_size"):
        c.detections_from_message(m.Detection2DArray(), size)


def test_detections_message_refuses_a_non_finite_box():
    with pytest.raises(c.ConversionError, match="detection"):
        c.detections_message([Detection(Box(0.0, 0.0, NAN, 5.0), "cup", 0.5)], 0.0, "camera")
