"""The recording's channels: topic names and the schema each one carries (the file's contract).

Why: the recorder, the reader, the movie and the tests must agree on names; a Foxglove layout
does too. Well-known Foxglove schemas (protobuf, ``foxglove.*``) are used wherever one fits, so
the file opens in Foxglove with no plugin; the rest is JSON with a JSON Schema.
"""

from __future__ import annotations

CAMERA = "/camera/image"                  # foxglove.CompressedImage (JPEG), one per rendered frame
CAMERA_INFO = "/camera/calibration"        # foxglove.CameraCalibration, with each frame
ANNOTATIONS = "/camera/annotations"        # foxglove.ImageAnnotations: detector and VLM boxes
TF = "/tf"                                 # foxglove.FrameTransforms: world->base_link->camera, per tick
SCENE = "/world"                           # foxglove.SceneUpdate: walls, crates, objects (start and end)
SEEN_MAP = "/seen_map"                     # foxglove.Grid: what the camera has seen, 1 Hz and at the end
CMD_VEL = "/cmd_vel"                       # JSON: the velocity command reaching the robot, per tick
MUX = "/mux"                               # JSON: the velocity mux's state (active source, live, locks)
TREE = "/tree"                             # JSON: every node's status and feedback, per tick
TREE_STRUCTURE = "/tree/structure"         # JSON: the tree's shape (once, at the start)
VLM = "/vlm"                               # JSON: VLM requests, raw answers and verdicts
LLM = "/llm"                               # JSON: the LLM's request, raw answer and verdict
LOG = "/log"                               # foxglove.Log: the run's log lines
SUMMARY = "/summary"                       # JSON: the run's summary (once, at the end)

#: Topic -> schema name, as the file's Schema records name them.
SCHEMAS = {
    CAMERA: "foxglove.CompressedImage",
    CAMERA_INFO: "foxglove.CameraCalibration",
    ANNOTATIONS: "foxglove.ImageAnnotations",
    TF: "foxglove.FrameTransforms",
    SCENE: "foxglove.SceneUpdate",
    SEEN_MAP: "foxglove.Grid",
    CMD_VEL: "treehound.CmdVel",
    MUX: "treehound.MuxStatus",
    TREE: "treehound.TreeTick",
    TREE_STRUCTURE: "treehound.TreeStructure",
    VLM: "treehound.VlmEvent",
    LLM: "treehound.LlmEvent",
    LOG: "foxglove.Log",
    SUMMARY: "treehound.RunSummary",
}

#: Frame ids of the transforms.
WORLD_FRAME = "world"
BASE_FRAME = "base_link"
CAMERA_FRAME = "camera_optical"

#: The metadata record's name (scenario, tree, seed, tick rate ...).
METADATA_NAME = "treehound.run"


def to_ns(seconds: float) -> int:
    """Robot seconds to MCAP nanoseconds (the one clock: the sim's, never the wall's)."""
    return int(round(seconds * 1e9))
