"""Reading a scenario file with bounded work: size, node, alias and nesting limits (SIMULATION).

Why: a scenario file is user input, and YAML is a small language with a big appetite (an
alias bomb, a 50 MB file). The bounded reader itself lives in :mod:`perception.input_files`,
because the ROS 2 robot reads its config within the same limits and ``sim`` and ``ros2``
never import each other. This module keeps the names its callers have always imported and
gives the reader's errors the scenario's own class: every error is a
:class:`ScenarioFileError` (a limit crossed is its subclass :class:`InputLimitError`), so an
``except ScenarioFileError`` catches what it always caught.

Suite files (``treehound eval``) are read by the same functions within the same limits;
``what`` names the kind of document in their messages ("suite file too large: ...").
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable, Union

from perception import input_files
from perception.input_files import (MAX_ALIASES, MAX_DEPTH, MAX_FILE_BYTES, MAX_NODES, QUOTE_CHARS,
                                    BoundedSafeLoader, InputFileError, quote)

__all__ = ["MAX_ALIASES", "MAX_DEPTH", "MAX_FILE_BYTES", "MAX_NODES", "QUOTE_CHARS", "BoundedSafeLoader",
           "InputLimitError", "ScenarioFileError", "load_json_text", "load_yaml_text", "quote",
           "read_scenario_data"]


class ScenarioFileError(InputFileError):
    """A scenario file that cannot be read within the limits, or is not YAML/JSON."""


class InputLimitError(ScenarioFileError, input_files.InputLimitError):
    """A document beyond a limit: too many bytes, nodes or aliases, or nested too deep."""


def _as_scenario_error(read: Callable[[], Any]) -> Any:
    """Runs a reader of :mod:`perception.input_files`, its errors re-raised as this module's classes."""
    try:
        return read()
    except ScenarioFileError:
        raise
    except input_files.InputLimitError as error:
        raise InputLimitError(str(error)) from None
    except InputFileError as error:
        raise ScenarioFileError(str(error)) from None


def load_yaml_text(text: str, what: str = "scenario file") -> Any:
    """Parses one YAML document within the limits (YAML 1.2 floats).

    Args:
        text: the document.
        what: its kind, for the messages.

    Raises:
        ScenarioFileError: a limit crossed, or malformed YAML (first line of the parser's message).
    """
    return _as_scenario_error(lambda: input_files.load_yaml_text(text, what))


def load_json_text(text: str, what: str = "scenario file") -> Any:
    """Parses JSON within the size limit.

    Raises:
        ScenarioFileError: too large, or malformed JSON.
    """
    return _as_scenario_error(lambda: input_files.load_json_text(text, what))


def read_scenario_data(path: Union[str, Path], what: str = "scenario file") -> Any:
    """Reads and parses a ``.json`` (JSON) or any other (YAML) scenario file, within the limits.

    Args:
        path: the file.
        what: the document's kind, for the messages (``"suite file"`` for a suite).

    Returns:
        The parsed document (not yet validated as a scenario).

    Raises:
        ScenarioFileError: missing, unreadable, too large, not UTF-8, or malformed.
    """
    return _as_scenario_error(lambda: input_files.read_input_data(path, what))
