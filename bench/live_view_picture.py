"""Draws docs/live_view.png from what a WebSocket viewer received during a ``--live`` run.

Why: the picture of the live view must show what goes over the wire, not the file. A run is
served on loopback to the tests' viewer (``tests/live_viewer.py``); the frame (``/camera/image``)
with the most boxes is decoded from the bytes the viewer got, the ``/camera/annotations``
message of the same log time is decoded with the protobuf schema the server advertised, and its
boxes and labels are drawn on the frame as Foxglove's Image panel draws them.

Run: ``PYTHONPATH=. MUJOCO_GL=egl .venv/bin/python bench/live_view_picture.py [OUT.png]``
"""

from __future__ import annotations

import base64
import sys
import time

import cv2
import numpy as np
from mcap.records import Schema

import sim  # noqa: F401  (headless GL)
from sim.episode import run_episode
from tests.live_viewer import Viewer
from treehound.recording import topics
from treehound.recording.reader import _protobuf_class
from treehound.recording.recorder import Recorder


def main(out: str = "docs/live_view.png") -> None:
    recorder = Recorder(None, live=("127.0.0.1", 0))
    viewer = Viewer(recorder.writer.url)
    viewer.subscribe_all({topics.CAMERA, topics.ANNOTATIONS})
    while recorder.writer.viewers.subscriptions < len(viewer.channels):
        time.sleep(0.02)
    url = recorder.writer.url
    episode = run_episode("ball_in_view", detector="yolo", args={"query": "red ball"}, recorder=recorder)
    viewer.wait_for(topics.CAMERA, recorder.frames)
    recorder.finish(episode.summary)
    viewer.close()
    classes = {}
    for channel in viewer.channels.values():
        if channel["topic"] in (topics.CAMERA, topics.ANNOTATIONS):
            schema = Schema(id=channel["id"], name=channel["schemaName"], encoding="protobuf",
                            data=base64.b64decode(channel["schema"]))
            classes[channel["topic"]] = _protobuf_class(schema)
    notes = {t: classes[topics.ANNOTATIONS].FromString(p) for t, p in viewer.messages[topics.ANNOTATIONS]}
    log_time, payload = max(viewer.messages[topics.CAMERA], key=lambda m: (len(notes[m[0]].points), m[0]))
    image = classes[topics.CAMERA].FromString(payload)
    frame = cv2.imdecode(np.frombuffer(image.data, np.uint8), cv2.IMREAD_COLOR)
    scale = 3  # the camera's 320x240 drawn larger, so the labels can be read
    frame = cv2.resize(frame, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
    line = 0
    for points, text in zip(notes[log_time].points, notes[log_time].texts):
        c = points.outline_color
        bgr = (int(255 * c.b), int(255 * c.g), int(255 * c.r))
        xy = np.array([[scale * p.x, scale * p.y] for p in points.points], np.int32)
        cv2.polylines(frame, [xy], True, bgr, 2)
        line += 1  # labels listed top left: Foxglove draws them at the box, where they overlap here
        cv2.putText(frame, text.text, (8, 22 * line), cv2.FONT_HERSHEY_SIMPLEX, 0.6, bgr, 2, cv2.LINE_AA)
    cv2.putText(frame, f"{url}  {topics.CAMERA}  "
                f"t={log_time / 1e9:.1f}s robot time", (8, frame.shape[0] - 10), cv2.FONT_HERSHEY_SIMPLEX, 0.6,
                (255, 255, 255), 1, cv2.LINE_AA)
    cv2.imwrite(out, frame)
    print(f"wrote {out}: frame at {log_time / 1e9:.2f} s with {len(notes[log_time].points)} boxes, "
          f"{len(viewer.messages[topics.CAMERA])} frames received")


if __name__ == "__main__":
    main(*sys.argv[1:])
