"""Shared fixtures: headless rendering and a clean blackboard for every test."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import py_trees  # noqa: E402
import pytest  # noqa: E402


@pytest.fixture(autouse=True)
def clean_blackboard():
    py_trees.blackboard.Blackboard.storage.clear()
    yield
    py_trees.blackboard.Blackboard.storage.clear()
