"""Fuzzing scenario files: random YAML/JSON documents and random mutations of the named worlds.

Every outcome must be a world MuJoCo builds and steps without a warning, or a
:class:`ScenarioError` (a ``ValueError``) whose message is one short line (the CLI prints it
as its one line, exit 2); never another exception, and never more than a bounded amount of
memory. The example counts are modest so the file runs in seconds.
"""

from __future__ import annotations

import json
import math
import tracemalloc

import mujoco
import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sim.scenarios import Scenario, ScenarioError, load_scenario_file, scenario_definition, scenario_names
from sim.scene import build_mjcf

numbers = st.one_of(
    st.integers(min_value=-10**30, max_value=10**30),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0, -1, 1e308, -1e308, 1e-308, 10**400, 0.5, 2.0, 4.9, 5.0, 5.1, 200.0, 1e3, 86401.0]),
)
scalars = st.one_of(st.none(), st.booleans(), numbers, st.text(max_size=20),
                    st.sampled_from(["sports ball", "cup", "red", "ball", "1e308", "", "obj:x:0", 'a"b']))
values = st.recursive(scalars, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                        st.dictionaries(st.text(max_size=8), inner, max_size=4)),
                      max_leaves=12)
FIELDS = ["name", "description", "arena", "robot", "objects", "obstacles", "goal", "query", "success_radius_m",
          "time_limit_s", "width", "depth", "x", "y", "yaw_deg", "class", "color", "size"]
documents = st.dictionaries(st.sampled_from(FIELDS), values, max_size=8)


def check_outcome(load) -> None:
    """Runs ``load``; a scenario must build and step cleanly, an error must be one short line.

    Loading and validating (errors and their messages included) must stay within 32 MB of
    Python allocations: the limits bound the work, whatever the document.
    """
    tracemalloc.start()
    try:
        scenario = load()
    except ScenarioError as error:
        message = str(error)
        assert "\n" not in message and len(message) < 400, message[:500]
        return
    finally:
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        assert peak < 32 * 2**20, peak
    assert isinstance(scenario, Scenario)
    model = mujoco.MjModel.from_xml_string(build_mjcf(scenario))
    data = mujoco.MjData(model)
    x0, y0, yaw0 = scenario.robot
    data.qpos[:3] = (x0, y0, math.radians(yaw0))
    for _ in range(20):
        mujoco.mj_step(model, data)
    assert np.all(np.isfinite(data.qpos))
    assert all(w.number == 0 for w in data.warning), [(i, w.number) for i, w in enumerate(data.warning)]


def _write(tmp_path_factory, text: str, suffix: str):
    path = tmp_path_factory.mktemp("fuzz") / f"scenario{suffix}"
    path.write_text(text, encoding="utf-8")
    return path


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                 HealthCheck.too_slow])
@given(document=st.one_of(documents, values), as_json=st.booleans())
def test_random_documents_build_or_fail_clearly(tmp_path_factory, document, as_json):
    if as_json:
        text = json.dumps(document, allow_nan=True)
    else:
        text = yaml.safe_dump(document, allow_unicode=True)
    path = _write(tmp_path_factory, text, ".json" if as_json else ".yaml")
    check_outcome(lambda: load_scenario_file(path))


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(text=st.text(max_size=200))
def test_random_text_builds_or_fails_clearly(tmp_path_factory, text):
    path = _write(tmp_path_factory, text, ".yaml")
    check_outcome(lambda: load_scenario_file(path))


def _paths(node, prefix=()):
    """Every path into a nested definition (dict keys and list indices)."""
    yield prefix
    if isinstance(node, dict):
        for key, value in node.items():
            yield from _paths(value, prefix + (key,))
    elif isinstance(node, list):
        for index, value in enumerate(node):
            yield from _paths(value, prefix + (index,))


@st.composite
def mutated_worlds(draw):
    definition = scenario_definition(draw(st.sampled_from(scenario_names())))
    for _ in range(draw(st.integers(1, 3))):
        paths = [p for p in _paths(definition) if p]
        path = draw(st.sampled_from(paths))
        parent = definition
        for step in path[:-1]:
            parent = parent[step]
        action = draw(st.sampled_from(["replace", "replace", "replace", "delete", "add"]))
        if action == "replace":
            parent[path[-1]] = draw(values)
        elif action == "delete":
            del parent[path[-1]]
        elif isinstance(parent, dict):
            parent[draw(st.sampled_from(FIELDS + ["extra"]))] = draw(values)
        else:
            parent.append(draw(values))
    return definition


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                 HealthCheck.too_slow])
@given(definition=mutated_worlds(), as_json=st.booleans())
def test_mutated_named_worlds_build_or_fail_clearly(tmp_path_factory, definition, as_json):
    text = json.dumps(definition, allow_nan=True) if as_json else yaml.safe_dump(definition, allow_unicode=True)
    path = _write(tmp_path_factory, text, ".json" if as_json else ".yaml")
    check_outcome(lambda: load_scenario_file(path))


@pytest.mark.parametrize("name", scenario_names())
def test_every_named_world_builds_cleanly(name, tmp_path_factory):
    path = _write(tmp_path_factory, yaml.safe_dump(scenario_definition(name)), ".yaml")
    check_outcome(lambda: load_scenario_file(path))


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(levels=st.integers(1, 12), width=st.integers(1, 12), where=st.sampled_from(["description", "name", "goal",
                                                                                  "objects", "extra"]))
def test_alias_pyramids_build_or_fail_clearly(tmp_path_factory, levels, width, where):
    lines = [f"l0: &l0 [{', '.join(['lol'] * width)}]"]
    for level in range(1, levels):
        lines.append(f"l{level}: &l{level} [{', '.join([f'*l{level - 1}'] * width)}]")
    document = "\n".join(lines) + f"\nname: pyramid\nobjects: []\n{where}: *l{levels - 1}\n"
    if where in ("name", "objects"):
        document = document.replace(f"\n{where}: []\n", "\n", 1).replace("name: pyramid\n", "", where == "name")
    path = _write(tmp_path_factory, document, ".yaml")
    check_outcome(lambda: load_scenario_file(path))
