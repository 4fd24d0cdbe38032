"""A treehound recording (``--record``) read as a bag for ``treehound perceive``.

Why: a team that recorded its runs with ``--record`` (on the simulator or on a ROS 2 robot) has
the camera as the tree saw it, and should be able to run another detector or VLM over those
frames as over a ROS 2 bag. A recording holds the camera as JPEG (``foxglove.CompressedImage``
on ``/camera/image``, each stamped with its frame's robot time) and its calibration; it holds
no depth, odometry or mount, so perception takes the monocular path with the assumed camera
pose, and the summary says so.
"""

from __future__ import annotations

from pathlib import Path

from ros2.bag import BagError, BagFrame, CameraBag
from perception.types import CameraIntrinsics
from treehound.recording import topics
from treehound.recording.reader import Recording, RecordingFileError


def is_recording(path: "str | Path") -> bool:
    """Whether ``path`` is one MCAP file whose camera channel is a treehound recording's."""
    path = Path(path)
    if not path.is_file() or path.suffix.lower() != ".mcap":
        return False
    try:
        recording = Recording.open(path, only={topics.CAMERA_INFO})
    except (RecordingFileError, ValueError):
        return False
    return recording.schemas.get(topics.CAMERA) == topics.SCHEMAS[topics.CAMERA] or \
        topics.CAMERA_INFO in recording.schemas


def open_recording(path: "str | Path") -> CameraBag:
    """The camera frames and calibration of a treehound recording, as :class:`ros2.bag.CameraBag`.

    Raises:
        BagError: no camera frames in it, or a frame that cannot be read.
    """
    path = Path(path)
    try:
        recording = Recording.open(path, only={topics.CAMERA, topics.CAMERA_INFO})
    except RecordingFileError as error:
        raise BagError(str(error)) from None
    frames = []
    for record in recording.topic(topics.CAMERA):
        stamp = record.data.timestamp.seconds + record.data.timestamp.nanos / 1e9
        frames.append(BagFrame(stamp, bytes(record.data.data), "jpeg"))
    if not frames:
        raise BagError(f"the recording {path} holds no camera frames on {topics.CAMERA}")
    frames.sort(key=lambda f: f.stamp)
    try:
        frames[0].rgb()
    except Exception as error:
        raise BagError(f"the first frame of {path} cannot be decoded: {error}") from None
    bag = CameraBag(path=path, camera_topic=topics.CAMERA, image_topics=[topics.CAMERA], frames=frames)
    calibration = recording.first(topics.CAMERA_INFO)
    if calibration is not None:
        k = list(calibration.data.K)
        bag.intrinsics = CameraIntrinsics(int(calibration.data.width), int(calibration.data.height),
                                          k[0], k[4], k[2], k[5])
    return bag
