"""Reading a user's YAML or JSON file with bounded work: size, node, alias and nesting limits.

Why: a scenario file, a suite file and a robot config are user input, and YAML is a small
language with a big appetite. An alias bomb ("billion laughs": nine levels of ten aliases
each) is a few hundred bytes that stand for 10**9 nodes; PyYAML builds it with shared
references, so it loads, and then the first ``str()`` of it (a description, an error message)
tries to write out every node. A 50 MB file parses for minutes in pure Python. So the file is
read only up to :data:`MAX_FILE_BYTES`, and the YAML composer counts every node *as expanded*
(an alias counts the whole subtree it stands for), every alias, and the nesting depth, and
stops at the first limit crossed, before anything is constructed. JSON is parsed by the
standard library within the same size limit.

Both robots read such files (the MuJoCo world its scenarios, the ROS 2 robot its config), and
those two rooms never import each other, so the reader lives here, below both. Each reader
raises its own error class derived from :class:`InputFileError` (``sim.scenario_file`` keeps
``ScenarioFileError``); ``what`` names the kind of document in the messages ("suite file too
large: ...", "robot config not found: ...").

PyYAML implements YAML 1.1, whose float rule needs a dot and a signed exponent, so ``1e3``
and ``2.5e3`` read as strings. YAML 1.2 (and JSON) read them as numbers, and so does this
loader, so a file means the same in either format.

Nothing parsed from the file is ever written into an error message whole: :func:`quote`
gives at most :data:`QUOTE_CHARS` characters of any value, however large or recursive.
"""

from __future__ import annotations

import json
import re
import reprlib
from pathlib import Path
from typing import Any, Union

import yaml

#: Largest file read, bytes (a scenario of 200 objects and 200 crates is ~40 kB).
MAX_FILE_BYTES = 256 * 1024
#: Most YAML nodes, counted as expanded (an alias counts every node of what it stands for).
MAX_NODES = 20_000
#: Most aliases (``*name``) in one file.
MAX_ALIASES = 100
#: Deepest nesting of YAML collections (a scenario needs 4, a robot config 3).
MAX_DEPTH = 32
#: Longest quotation of a file's value in an error message.
QUOTE_CHARS = 60

_REPR = reprlib.Repr()
_REPR.maxlevel = 2
_REPR.maxstring = QUOTE_CHARS
_REPR.maxother = QUOTE_CHARS
_REPR.maxlong = QUOTE_CHARS
for _name in ("maxlist", "maxtuple", "maxdict", "maxset", "maxfrozenset", "maxdeque", "maxarray"):
    setattr(_REPR, _name, 4)


class InputFileError(ValueError):
    """A user's file that cannot be read within the limits, or is not YAML/JSON."""


class InputLimitError(InputFileError):
    """A document beyond a limit: too many bytes, nodes or aliases, or nested too deep."""


def quote(value: Any) -> str:
    """A short, bounded ``repr`` of any parsed value, for error messages.

    Args:
        value: anything a YAML/JSON parser can return (possibly huge, possibly recursive).

    Returns:
        At most :data:`QUOTE_CHARS` characters.
    """
    try:
        text = _REPR.repr(value)
    except Exception:  # a repr that fails (an int too long to print) must not hide the real error
        text = f"<{type(value).__name__}>"
    return text if len(text) <= QUOTE_CHARS else text[:QUOTE_CHARS - 3] + "..."


class BoundedSafeLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that refuses documents beyond the node, alias and depth limits.

    The counts are made while composing, so a bomb is stopped after at most
    :data:`MAX_NODES` nodes of work, before any Python object is constructed.
    """

    max_nodes = MAX_NODES
    max_aliases = MAX_ALIASES
    max_depth = MAX_DEPTH

    def __init__(self, stream: Any, what: str = "scenario file") -> None:
        super().__init__(stream)
        self.what = what  # the document's kind, for the messages
        self._expanded_nodes = 0
        self._aliases = 0
        self._depth = 0
        self._subtree_size: dict[int, int] = {}  # id(node) -> its expanded node count

    def _count(self, nodes: int) -> None:
        self._expanded_nodes += nodes
        if self._expanded_nodes > self.max_nodes:
            raise InputLimitError(f"{self.what} too large: more than {self.max_nodes} YAML nodes "
                                  "(aliases expanded)")

    def compose_node(self, parent: Any, index: Any) -> Any:
        if self.check_event(yaml.AliasEvent):
            self._aliases += 1
            if self._aliases > self.max_aliases:
                raise InputLimitError(f"{self.what} has more than {self.max_aliases} YAML aliases")
            anchored = self.anchors.get(self.peek_event().anchor)
            # An alias to a collection still being composed (recursive) counts as one node.
            self._count(1 if anchored is None else self._subtree_size.get(id(anchored), 1))
            return super().compose_node(parent, index)
        self._depth += 1
        if self._depth > self.max_depth:
            raise InputLimitError(f"{self.what} nested deeper than {self.max_depth} levels")
        before = self._expanded_nodes
        self._count(1)
        try:
            node = super().compose_node(parent, index)
        finally:
            self._depth -= 1
        self._subtree_size[id(node)] = self._expanded_nodes - before
        return node


# YAML 1.2 core schema floats that YAML 1.1 reads as strings: an exponent without a sign or
# without a dot (``1e3``, ``2.5e3``, ``-1E-2``). The dotted forms PyYAML already reads.
BoundedSafeLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)[eE][-+]?[0-9]+$"),
    list("-+0123456789."))


def load_yaml_text(text: str, what: str = "scenario file") -> Any:
    """Parses one YAML document within the limits (YAML 1.2 floats).

    Args:
        text: the document.
        what: its kind, for the messages.

    Raises:
        InputLimitError: a limit crossed.
        InputFileError: malformed YAML (first line of the parser's message).
    """
    if len(text) > MAX_FILE_BYTES:
        raise InputLimitError(f"{what} too large: more than {MAX_FILE_BYTES} characters")
    try:
        loader = BoundedSafeLoader(text, what)  # the reader already rejects control characters here
    except yaml.YAMLError as error:
        raise InputFileError(f"malformed {what}: not valid YAML: {_yaml_problem(error)}") from None
    try:
        return loader.get_single_data()
    except InputFileError:
        raise
    except (yaml.YAMLError, ValueError, TypeError, OverflowError, RecursionError) as error:
        # ValueError: e.g. an integer too long to convert; TypeError: an unhashable key.
        raise InputFileError(f"malformed {what}: not valid YAML: {_yaml_problem(error)}") from None
    finally:
        loader.dispose()


def load_json_text(text: str, what: str = "scenario file") -> Any:
    """Parses JSON within the size limit.

    Raises:
        InputLimitError: too large.
        InputFileError: malformed JSON.
    """
    if len(text) > MAX_FILE_BYTES:
        raise InputLimitError(f"{what} too large: more than {MAX_FILE_BYTES} characters")
    try:
        return json.loads(text)
    except (ValueError, RecursionError) as error:  # JSONDecodeError, an integer too long, deep nesting
        raise InputFileError(f"malformed {what}: not valid JSON: {first_line(error)}") from None


def read_input_data(path: Union[str, Path], what: str = "scenario file") -> Any:
    """Reads and parses a ``.json`` (JSON) or any other (YAML) file, within the limits.

    The size is checked before reading, and at most one byte past the limit is read, so a
    huge file (or one growing while read) costs nothing.

    Args:
        path: the file.
        what: the document's kind, for the messages (``"suite file"`` for a suite).

    Returns:
        The parsed document (not yet validated).

    Raises:
        InputLimitError: too large, or beyond a YAML limit.
        InputFileError: missing, not a file, unreadable, not UTF-8, or malformed.
    """
    path = Path(path)
    if not path.is_file():
        raise InputFileError(f"{what} not found: {path}" if not path.exists() else
                             f"{what} {path} is a directory, not a file" if path.is_dir() else
                             f"{what} {path} is not a regular file")
    try:
        size = path.stat().st_size
        if size > MAX_FILE_BYTES:
            raise InputLimitError(f"{what} {path} is {size} bytes, more than the limit of "
                                  f"{MAX_FILE_BYTES} bytes")
        with open(path, "rb") as handle:
            raw = handle.read(MAX_FILE_BYTES + 1)
    except OSError as error:
        raise InputFileError(f"cannot read {what} {path}: {error.strerror or error}") from None
    if len(raw) > MAX_FILE_BYTES:
        raise InputLimitError(f"{what} {path} is more than the limit of {MAX_FILE_BYTES} bytes")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as error:
        raise InputFileError(f"cannot read {what} {path}: not UTF-8 text ({error.reason} "
                             f"at byte {error.start})") from None
    try:
        return load_json_text(text, what) if path.suffix.lower() == ".json" else load_yaml_text(text, what)
    except InputFileError as error:
        raise type(error)(f"{path}: {error}") from None


def _yaml_problem(error: BaseException) -> str:
    """PyYAML's problem and where it is (``expected ',' or ']', but got '<stream end>' (line 3, column 1)``).

    PyYAML's message puts the context first and the place on later lines; one line needs the
    problem itself and the line and column of it.
    """
    if isinstance(error, yaml.MarkedYAMLError) and (error.problem or error.context):
        mark = error.problem_mark if error.problem else error.context_mark
        place = f" (line {mark.line + 1}, column {mark.column + 1})" if mark is not None else ""
        return first_line(Exception(f"{error.problem or error.context}{place}"))
    return first_line(error)


def first_line(error: BaseException) -> str:
    """The first line of an error's message, at most 200 characters (a parser's run to several)."""
    lines = str(error).strip().splitlines()
    line = lines[0] if lines else type(error).__name__
    return line if len(line) <= 200 else line[:197] + "..."
