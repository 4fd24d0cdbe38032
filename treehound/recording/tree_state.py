"""A py_trees tree to JSON and back: its shape once, its statuses and feedback every tick.

Why: ``treehound replay`` must print the tree exactly as ``treehound run`` did, from the file
alone. py_trees' unicode renderer needs only each node's kind (its symbol), name, status and
feedback message, so the recording keeps those and :func:`rebuild` makes a stand-in tree of
plain py_trees nodes with the same shape, on which :func:`apply_tick` sets a tick's statuses.
Nodes are listed in ``root.iterate()`` order, the trace's order, so a tick's status string
is the trace's column.
"""

from __future__ import annotations

from typing import Any, Sequence

import py_trees

_STATUS = {py_trees.common.Status.SUCCESS: "S", py_trees.common.Status.FAILURE: "F",
           py_trees.common.Status.RUNNING: "R", py_trees.common.Status.INVALID: "-"}
_FROM_CHAR = {char: status for status, char in _STATUS.items()}


class _Leaf(py_trees.behaviour.Behaviour):
    """A stand-in leaf: it is never ticked, its status is set from the recording."""

    def update(self) -> py_trees.common.Status:
        return self.status


def node_kind(node: py_trees.behaviour.Behaviour) -> str:
    """The renderer's kind of ``node``: sequence, selector, parallel, decorator or behaviour."""
    if isinstance(node, py_trees.composites.Sequence):
        return "sequence"
    if isinstance(node, py_trees.composites.Selector):
        return "selector"
    if isinstance(node, py_trees.composites.Parallel):
        return "parallel"
    if isinstance(node, py_trees.decorators.Decorator):
        return "decorator"
    return "behaviour"


def structure(node: py_trees.behaviour.Behaviour) -> dict[str, Any]:
    """The tree's shape: name, kind, class, memory flag and children, nested."""
    return {"name": node.name, "kind": node_kind(node), "class": type(node).__name__,
            "memory": bool(getattr(node, "memory", False)),
            "children": [structure(child) for child in node.children]}


def statuses(root: py_trees.behaviour.Behaviour) -> str:
    """Every node's status as one character (S, F, R, -), in ``iterate()`` order (the trace's)."""
    return "".join(_STATUS[node.status] for node in root.iterate())


def feedback(root: py_trees.behaviour.Behaviour) -> list[str]:
    """Every node's feedback message, in ``iterate()`` order."""
    return [node.feedback_message for node in root.iterate()]


def rebuild(shape: dict[str, Any]) -> py_trees.behaviour.Behaviour:
    """A stand-in tree of plain py_trees nodes with ``shape``'s names, kinds and children.

    Raises:
        ValueError: a node of unknown kind, or a decorator without exactly one child.
    """
    kind, name = shape["kind"], shape["name"]
    children = [rebuild(child) for child in shape.get("children", [])]
    if kind == "sequence":
        return py_trees.composites.Sequence(name, memory=shape.get("memory", False), children=children)
    if kind == "selector":
        return py_trees.composites.Selector(name, memory=shape.get("memory", False), children=children)
    if kind == "parallel":
        return py_trees.composites.Parallel(name, policy=py_trees.common.ParallelPolicy.SuccessOnAll(),
                                            children=children)
    if kind == "decorator":
        if len(children) != 1:
            raise ValueError(f"decorator {name!r} has {len(children)} children in the recording")
        return py_trees.decorators.PassThrough(name=name, child=children[0])
    if kind == "behaviour":
        node = _Leaf(name)
        for child in children:  # a custom leaf that holds children: keep the shape
            node.children.append(child)
            child.parent = node
        return node
    raise ValueError(f"unknown node kind {kind!r} in the recording")


def apply_tick(root: py_trees.behaviour.Behaviour, status_chars: str, messages: Sequence[str]) -> None:
    """Sets a recorded tick's statuses and feedback messages on a :func:`rebuild` tree.

    Raises:
        ValueError: the tick names a different number of nodes than the tree has.
    """
    nodes = list(root.iterate())
    if len(nodes) != len(status_chars) or len(nodes) != len(messages):
        raise ValueError(f"the recorded tick has {len(status_chars)} statuses for a tree of {len(nodes)} nodes")
    for node, char, message in zip(nodes, status_chars, messages):
        node.status = _FROM_CHAR[char]
        node.feedback_message = message
