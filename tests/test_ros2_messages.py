"""The ROS 2 message types are ROS 2's, byte for byte, as an independent implementation reads them.

Why: a stock ROS 2 node must read what the robot room writes, with no bridge. ``rosbags`` is a
pure-Python ROS 2 CDR implementation with its own typestores for Humble and Jazzy (written
independently of ``ros2/messages.py``); vision_msgs 4.1.1, which it does not ship, is
registered from the released ``.msg`` files in tests/data/vision_msgs. Every type must carry
the ROS 2 name, the same fields in the same order with the same types, and the same bytes
both ways for generated values.
"""

from __future__ import annotations

import subprocess
import sys
import typing
from dataclasses import dataclass
from pathlib import Path

import pytest

pytest.importorskip("cyclonedds")
pytest.importorskip("rosbags")

import numpy as np  # noqa: E402
from cyclonedds.idl import IdlStruct  # noqa: E402
from cyclonedds.idl.types import array, float64, int32, sequence  # noqa: E402
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from rosbags.typesys import Stores, get_types_from_msg, get_typestore  # noqa: E402

from ros2 import messages as m  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
VISION_MSGS = ROOT / "tests" / "data" / "vision_msgs"
_INT_RANGES = {"int32": (-2**31, 2**31 - 1), "uint32": (0, 2**32 - 1), "uint8": (0, 255)}
_NUMPY = {"int32": np.int32, "uint32": np.uint32, "uint8": np.uint8, "float64": np.float64, "bool": np.bool_}


def _typestore(store: Stores):
    typestore = get_typestore(store)
    types = {}
    for path in sorted(VISION_MSGS.glob("*.msg")):
        types.update(get_types_from_msg(path.read_text(), f"vision_msgs/msg/{path.stem}"))
    typestore.register(types)
    return typestore


STORES = {"humble": _typestore(Stores.ROS2_HUMBLE), "jazzy": _typestore(Stores.ROS2_JAZZY)}


def _hints(cls: type) -> dict[str, object]:
    return typing.get_type_hints(cls, include_extras=True)


def _shape(hint) -> tuple:
    """A field type of ours, spelled as rosbags spells one: (kind, ...)."""
    if isinstance(hint, type) and issubclass(hint, IdlStruct):
        return ("name", m.ros_type_name(hint))
    if hint is str:
        return ("base", "string")
    if hint is bool:
        return ("base", "bool")
    if hint is bytes:  # sequence<uint8> on the wire
        return ("sequence", ("base", "uint8"), 0)
    meta = hint.__metadata__[0]
    if isinstance(meta, str):
        return ("base", meta)
    if isinstance(meta, sequence):
        return ("sequence", _shape(meta.subtype), meta.max_length or 0)
    if isinstance(meta, array):
        return ("array", _shape(meta.subtype), meta.length)
    raise AssertionError(f"unexpected field type {hint!r}")


def _rosbags_shape(node) -> tuple:
    kind, detail = node
    if kind.name == "BASE":
        return ("base", detail[0])
    if kind.name == "NAME":
        return ("name", detail)
    sub, size = detail
    return ("sequence" if kind.name == "SEQUENCE" else "array", _rosbags_shape(sub), size)


def field_differences(cls: type, typestore) -> list[str]:
    """How our fields of ``cls`` differ from the typestore's definition (empty: none)."""
    ours = [(name, _shape(hint)) for name, hint in _hints(cls).items()]
    theirs = [(name, _rosbags_shape(node)) for name, node in typestore.fielddefs[m.ros_type_name(cls)][1]]
    return [f"ours {a} / theirs {b}" for a, b in zip(ours, theirs) if a != b] + (
        [f"{len(ours)} fields, theirs {len(theirs)}"] if len(ours) != len(theirs) else [])


def _strategy(hint):
    if isinstance(hint, type) and issubclass(hint, IdlStruct):
        return st.builds(hint, **{name: _strategy(h) for name, h in _hints(hint).items()})
    if hint is str:
        return st.text(st.characters(blacklist_categories=("Cs",), blacklist_characters="\x00"), max_size=8)
    if hint is bool:
        return st.booleans()
    if hint is bytes:
        return st.binary(max_size=24)
    meta = hint.__metadata__[0]
    if meta == "float64":
        return st.floats(allow_nan=False)
    if isinstance(meta, str):
        return st.integers(*_INT_RANGES[meta])
    if isinstance(meta, sequence):
        return st.lists(_strategy(meta.subtype), max_size=2)
    return st.lists(_strategy(meta.subtype), min_size=meta.length, max_size=meta.length)


def to_rosbags(value, hint, typestore):
    """Our message value as the typestore's own message object."""
    if isinstance(hint, type) and issubclass(hint, IdlStruct):
        cls = typestore.types[m.ros_type_name(hint)]
        return cls(**{name: to_rosbags(getattr(value, name), h, typestore) for name, h in _hints(hint).items()})
    if hint is bytes:
        return np.frombuffer(value, dtype=np.uint8).copy()
    meta = getattr(hint, "__metadata__", (None,))[0]
    if isinstance(meta, (sequence, array)):
        sub = getattr(meta.subtype, "__metadata__", (None,))[0]
        if sub in _NUMPY:  # rosbags holds primitive arrays as numpy arrays
            return np.array(value, dtype=_NUMPY[sub])
        return [to_rosbags(v, meta.subtype, typestore) for v in value]
    return value


def from_rosbags(value, hint):
    """A typestore message object as our message value."""
    if isinstance(hint, type) and issubclass(hint, IdlStruct):
        return hint(**{name: from_rosbags(getattr(value, name), h) for name, h in _hints(hint).items()})
    if hint is bytes:
        return bytes(np.asarray(value, dtype=np.uint8))
    meta = getattr(hint, "__metadata__", (None,))[0]
    if isinstance(meta, (sequence, array)):
        if isinstance(value, np.ndarray):
            return value.tolist()
        return [from_rosbags(v, meta.subtype) for v in value]
    return value


@pytest.mark.parametrize("cls", m.ALL_TYPES, ids=lambda c: c.__name__)
def test_each_type_is_named_and_laid_out_as_in_humble_and_jazzy(cls):
    name = m.ros_type_name(cls)
    package, _, type_name = name.split("/")
    assert cls.__name__ == type_name
    assert cls.__idl_typename__ == f"{package}::msg::dds_::{type_name}_"
    for distro, typestore in STORES.items():
        assert name in typestore.fielddefs, f"{name} is not a {distro} type"
        assert field_differences(cls, typestore) == [], distro


@pytest.mark.parametrize("cls", m.ALL_TYPES, ids=lambda c: c.__name__)
@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_generated_values_cross_rosbags_both_ways(cls, data):
    value = data.draw(_strategy(cls))
    ours = value.serialize()
    if sys.byteorder == "little":  # XCDR1 / PLAIN_CDR, little endian: as rmw_cyclonedds writes
        assert ours[:4] == b"\x00\x01\x00\x00"
    for distro, typestore in STORES.items():
        name = m.ros_type_name(cls)
        assert from_rosbags(typestore.deserialize_cdr(ours, name), cls) == value, distro
        theirs = bytes(typestore.serialize_cdr(to_rosbags(value, cls, typestore), name))
        assert theirs == ours, distro
        assert cls.deserialize(theirs) == value, distro


@dataclass
class WrongTime(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    """builtin_interfaces/Time with a signed ``nanosec``: a mistake the checks must catch."""

    sec: int32 = 0
    nanosec: int32 = 0


@dataclass
class WrongPoint2D(IdlStruct, typename="vision_msgs::msg::dds_::Point2D_"):
    """vision_msgs/Point2D with its fields swapped: a mistake the checks must catch."""

    y: float64 = 0.0
    x: float64 = 0.0


def test_a_wrong_field_is_caught_by_both_checks():
    typestore = STORES["jazzy"]
    assert field_differences(WrongTime, typestore) == ["ours ('nanosec', ('base', 'int32')) / theirs "
                                                  "('nanosec', ('base', 'uint32'))"]
    assert len(field_differences(WrongPoint2D, typestore)) == 2
    decoded = typestore.deserialize_cdr(WrongPoint2D(y=1.0, x=2.0).serialize(), "vision_msgs/msg/Point2D")
    assert (decoded.x, decoded.y) == (1.0, 2.0)  # the bytes say x = 1: the swap shows in values


def test_image_bytes_stay_bytes_and_cross_rosbags():
    depth = np.linspace(0.5, 4.0, 12 * 16, dtype=np.float32).reshape(12, 16)
    image = m.Image(header=m.Header(stamp=m.Time(3, 500), frame_id="camera"), height=12, width=16,
                    encoding="32FC1", is_bigendian=0, step=64, data=depth.tobytes())
    wire = image.serialize()
    back = m.Image.deserialize(wire)
    assert type(back.data) is bytes and back == image
    decoded = STORES["humble"].deserialize_cdr(wire, "sensor_msgs/msg/Image")
    assert np.array_equal(np.frombuffer(decoded.data.tobytes(), dtype="<f4").reshape(12, 16), depth)


def test_ros_type_name_refuses_a_class_without_a_ros_name():
    with pytest.raises(ValueError, match="DDS type name"):
        m.ros_type_name(int)

    class Plain(IdlStruct, typename="demo::Plain"):
        pass

    with pytest.raises(ValueError, match="demo::Plain"):
        m.ros_type_name(Plain)


def test_all_types_lists_every_message_class_once():
    defined = [v for v in vars(m).values() if isinstance(v, type) and issubclass(v, IdlStruct) and v is not IdlStruct]
    assert sorted(c.__name__ for c in defined) == sorted(c.__name__ for c in m.ALL_TYPES)
    assert len(set(m.ALL_TYPES)) == len(m.ALL_TYPES) == 28


@pytest.mark.parametrize("module", ["ros2.messages", "ros2.qos", "ros2.convert"])
def test_without_the_binding_the_import_error_says_what_to_install(module):
    code = (f"import sys; sys.modules['cyclonedds'] = None\n"
            f"import ros2\n"
            f"try:\n    import {module}\nexcept ImportError as e:\n    print(e)\nelse:\n    print('imported')")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env={"PYTHONPATH": str(ROOT)},
                         capture_output=True, text=True, timeout=120)
    assert "pip install 'treehound[ros2]'" in out.stdout, out.stdout + out.stderr
