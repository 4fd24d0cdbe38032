"""The tree loader: module paths, file paths, and clear errors."""

from __future__ import annotations

import py_trees
import pytest

from trees.loader import TreeLoadError, load_tree, resolve


def test_module_path():
    func = resolve("trees.missions:find_object")
    assert func.__name__ == "find_object"
    assert resolve("find_object") is func  # bare names refer to trees.missions


def test_file_path_with_kwargs(tmp_path):
    source = tmp_path / "my_mission.py"
    source.write_text(
        "import py_trees\n"
        "def wait(name='waiting', robot=None):\n"
        "    return py_trees.behaviours.Running(name=name)\n")
    root = load_tree(f"{source}:wait", context={"robot": object(), "detector": object()}, args={"name": "hello"})
    assert isinstance(root, py_trees.behaviour.Behaviour)
    assert root.name == "hello"


def test_missing_module():
    with pytest.raises(TreeLoadError, match="no module named 'nope.nothing'"):
        resolve("nope.nothing:tree")


def test_missing_file(tmp_path):
    with pytest.raises(TreeLoadError, match="tree file not found"):
        resolve(f"{tmp_path}/absent.py:tree")


def test_missing_function():
    with pytest.raises(TreeLoadError, match="has no function 'no_such_mission'.*find_object"):
        resolve("trees.missions:no_such_mission")


def test_unknown_argument():
    with pytest.raises(TreeLoadError, match="has no parameter 'colour'"):
        load_tree("trees.missions:find_object", context={"robot": None, "detector": None}, args={"colour": "red"})


def test_missing_required_argument():
    with pytest.raises(TreeLoadError, match="cannot call"):
        load_tree("trees.missions:find_object", context={})


def test_rejected_argument_value(tmp_path):
    class Pose:
        x = y = yaw = 0.0

    class R:
        def pose(self):
            return Pose()

    with pytest.raises(TreeLoadError, match=r"budget_s must be in \[1, 86400\] s, got -5"):
        load_tree("trees.missions:find_object", context={"robot": R(), "detector": None}, args={"budget_s": -5})


def test_non_behaviour_result(tmp_path):
    source = tmp_path / "bad.py"
    source.write_text("def tree():\n    return 42\n")
    with pytest.raises(TreeLoadError, match="not a py_trees behaviour"):
        load_tree(f"{source}:tree")


def test_import_error_inside_file(tmp_path):
    source = tmp_path / "broken.py"
    source.write_text("import does_not_exist_anywhere\n")
    with pytest.raises(TreeLoadError, match="error while importing"):
        resolve(f"{source}:tree")
