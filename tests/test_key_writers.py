"""Each blackboard key has exactly the one writer ``behaviours.keys`` declares for it.

Why: the blackboard is the only channel between leaves, and a key with two writers makes the
data flow depend on tick order. The check reads what every leaf of every built tree actually
registered with py_trees (a client's ``writes``), so it cannot drift from the code. A
subclass of the declared writer is that writer (``AskAhead`` is a ``VerifyTarget`` that asks
without stopping), since it writes through the same code.
"""

from __future__ import annotations

import re
from collections import defaultdict
from pathlib import Path

import py_trees
import pytest

from behaviours import keys
from trees.missions import find_object
from trees.patterns import PATTERNS, build_pattern

from tests.test_patterns import BlindRobot, Detector


def _declared_class(cls: type, key_name: str) -> str:
    """The name of ``cls``, or of its base that is the key's declared writer (one code path writes it)."""
    declared = {key.name: key.writer for key in keys.ALL_KEYS}.get(key_name)
    return declared if declared in {base.__name__ for base in cls.__mro__} else cls.__name__


def _writers(*roots: py_trees.behaviour.Behaviour) -> dict[str, set[str]]:
    found: dict[str, set[str]] = defaultdict(set)
    for root in roots:
        for node in root.iterate():
            for client in vars(node).values():
                if isinstance(client, py_trees.blackboard.Client):
                    for name in client.write | client.exclusive:
                        found[name].add(_declared_class(type(node), name))
    return found


@pytest.fixture(scope="module")
def every_tree(tmp_path_factory) -> list[py_trees.behaviour.Behaviour]:
    trees = [build_pattern(p, BlindRobot(), Detector(), object(), "red ball", "sports ball", [(1.0, 0.0)]).root
             for p in PATTERNS]
    trees.append(find_object(BlindRobot(), Detector(), query="red ball", vlm=object(),
                             memory=tmp_path_factory.mktemp("m") / "memory.db").root)
    trees.append(find_object(BlindRobot(), Detector()).root)
    return trees


def test_every_written_key_is_declared_with_that_writer(every_tree):
    declared = {key.name: key.writer for key in keys.ALL_KEYS}
    writers = _writers(*every_tree)
    assert writers, "no leaf registered a write: the check reads nothing"
    undeclared = sorted(set(writers) - set(declared))
    assert not undeclared, f"written but not declared in behaviours.keys: {undeclared}"
    wrong = {name: sorted(classes) for name, classes in writers.items() if classes != {declared[name]}}
    assert not wrong, f"keys written by other classes than their one declared writer: {wrong}"


def test_every_declared_writer_is_one_class():
    for key in keys.ALL_KEYS:
        assert key.writer.isidentifier(), f"{key.name} declares {key.writer!r}: one class writes a key"


def _sources(*rooms: str):
    root = Path(__file__).resolve().parent.parent
    for room in rooms:
        for path in (root / room).rglob("*.py"):
            yield path.relative_to(root).as_posix(), path.read_text()


def test_only_the_keys_module_touches_py_trees_global_storage():
    touching = sorted(name for name, text in _sources("perception", "robot_api", "behaviours", "trees", "sim",
                                                        "treehound")
                      if "Blackboard.storage" in text)
    assert touching == ["behaviours/keys.py"], touching


def test_the_robots_and_the_application_read_no_leaf():
    """What a tree did reaches sim and the application through Mission.report() and
    keys.peek(), never by finding a leaf class in the tree and reading its attributes."""
    leaves = re.compile(r"^\s*(from behaviours\.(?!keys\b)\w+ import|import behaviours\.(?!keys\b))", re.M)
    reading = sorted(name for name, text in _sources("sim", "treehound") if leaves.search(text))
    assert not reading, reading
