"""The whitelist: the functions a model may select, and the verdict on what it selected.

Why: a robot moves on a tool call, so the name and every argument are checked against the
tool's JSON Schema (``jsonschema``: ``additionalProperties: false``, enums, types, required)
before anything else sees them; only an accepted :class:`ToolVerdict` ever becomes a mission
tree (``trees.commander``). A refusal is a verdict with a reason, logged, never an exception.

A well-formed call can still ask for the impossible, whichever tool the model picked: so the
person's request, and every argument a tool marks as a description of something to look
for, are then read against ``perception.llm.feasibility`` (nothing a camera can see, an
action the robot cannot do, something shut inside a fridge). The reason is the verdict's.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any, Mapping, Optional, Sequence

import jsonschema

from perception.llm.feasibility import CAN_DO, infeasible, unseeable
from perception.llm.reply import ParsedReply, ToolCall
from perception.params import require_query

# One log for the whole tool-call chain (``treehound.ask`` quiets it by this name).
log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ToolSpec:
    """One whitelisted function: its name, what it does, the JSON Schema of its arguments.

    Args:
        name: the function name the model must use.
        description: what the function does, for the model.
        parameters: JSON Schema of the arguments object (checked against the meta-schema).
        unavailable: when non-empty, the tool is known but refused with this reason (and
            not offered to the model), e.g. ``go_back_to`` without a spatial memory.
        described: the string arguments that describe something the robot will look for
            (``find_object``'s ``description``); each must be something a camera can look
            for (:func:`perception.llm.feasibility.unseeable`).
    """

    name: str
    description: str
    parameters: Mapping[str, Any]
    unavailable: str = ""
    described: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if not self.name or not self.name.replace("_", "").isalnum():
            raise ValueError(f"tool name must be a non-empty identifier, got {self.name!r}")
        jsonschema.Draft202012Validator.check_schema(dict(self.parameters))
        unknown = [a for a in self.described if a not in dict(self.parameters).get("properties", {})]
        if unknown:
            raise ValueError(f"{self.name}: described argument(s) {unknown} are not among its parameters")

    def definition(self) -> dict:
        """The OpenAI ``tools`` entry: ``{"type": "function", "function": {...}}``."""
        return {"type": "function", "function": {"name": self.name, "description": self.description,
                                                 "parameters": dict(self.parameters)}}


@dataclass(frozen=True)
class ToolVerdict:
    """The validator's decision on a reply. Only ``accepted`` verdicts ever become motion.

    Args:
        accepted: the call is whitelisted and its arguments match the tool's schema.
        call: the call considered (the first one), or ``None`` when there was none.
        reason: why it was accepted or rejected, in words.
        notes: what else is worth knowing (several calls, call read from content, ...).
        text: the model's text answer, to show a person (never acted on).
        unavailable: the model could not be asked at all (server down, HTTP error).
    """

    accepted: bool
    call: Optional[ToolCall]
    reason: str
    notes: tuple[str, ...] = ()
    text: str = ""
    unavailable: bool = False

    def to_dict(self) -> dict:
        return {"accepted": self.accepted, "reason": self.reason, "notes": list(self.notes), "text": self.text,
                "unavailable": self.unavailable}


def _schema_reason(error: jsonschema.ValidationError) -> str:
    where = "/".join(str(p) for p in error.absolute_path)
    message = error.message if len(error.message) <= 240 else error.message[:237] + "..."
    return f"{where}: {message}" if where else message


class ToolWhitelist:
    """The functions a model may select, each with the JSON Schema of its arguments.

    Args:
        tools: the whitelisted tools (names unique).
    """

    def __init__(self, tools: Sequence[ToolSpec]) -> None:
        names = [t.name for t in tools]
        duplicates = sorted({n for n in names if names.count(n) > 1})
        if duplicates:
            raise ValueError(f"duplicate tool name(s): {', '.join(duplicates)}")
        self.tools = {t.name: t for t in tools}
        self._validators = {t.name: jsonschema.Draft202012Validator(dict(t.parameters)) for t in tools}

    @property
    def offered(self) -> list[ToolSpec]:
        """The tools offered to the model (the unavailable ones are not)."""
        return [t for t in self.tools.values() if not t.unavailable]

    def definitions(self) -> list[dict]:
        """The request's ``tools`` list."""
        return [t.definition() for t in self.offered]

    def check(self, call: ToolCall) -> str:
        """Why ``call`` is refused, or ``""`` when it is whitelisted and well-formed."""
        if call.problem:
            return f"{call.name}: {call.problem}"
        tool = self.tools.get(call.name)
        if tool is None:
            return (f"unknown function {call.name[:80]!r} (allowed: {', '.join(t.name for t in self.offered)})")
        if tool.unavailable:
            return f"{call.name} is not available: {tool.unavailable}"
        errors = sorted(self._validators[call.name].iter_errors(call.arguments),
                        key=lambda e: (list(e.absolute_path), e.validator != "additionalProperties"))
        if errors:
            best = jsonschema.exceptions.best_match(errors)
            return f"{call.name}: bad arguments: {_schema_reason(best)}"
        for argument in tool.described:
            value = call.arguments.get(argument)
            try:
                # The same shape rules as a query typed at the command line: a description
                # becomes the mission's query, pasted into every VLM prompt and log line.
                require_query(value, argument)
            except ValueError as error:
                return f"{call.name}: bad arguments: {error}"
            why = unseeable(value) if isinstance(value, str) else ""
            if why:
                return f"{call.name}: {argument} {value[:80]!r} cannot be looked for: {why}; {CAN_DO}"
        return ""

    def judge(self, reply: ParsedReply, request: str = "") -> ToolVerdict:
        """The verdict on a parsed reply: the first call, validated. Logged when refused.

        Args:
            reply: what the server returned, read.
            request: the person's words, when known. A request the robot cannot do
                (:func:`perception.llm.feasibility.infeasible`) is refused whatever the
                model made of it, ``stop()`` included (the refusal holds the robot still
                as ``stop()`` does, and the person learns why), its reason first.
        """
        if reply.problem:
            verdict = ToolVerdict(False, None, reply.problem, reply.notes, reply.text)
        elif not reply.calls:
            verdict = ToolVerdict(False, None, "no tool call: the model answered in text (nothing moves)",
                                  reply.notes, reply.text)
        else:
            call = reply.calls[0]
            refusal = self.check(call)
            if refusal:
                verdict = ToolVerdict(False, call, refusal, reply.notes, reply.text)
            else:
                verdict = ToolVerdict(True, call, f"{call.name} is whitelisted and its arguments "
                                                  "match its schema", reply.notes, reply.text)
        why = infeasible(request) if isinstance(request, str) and request.strip() else ""
        if why:
            reason = f"the request cannot be done: {why}"
            if not verdict.accepted and why not in verdict.reason:  # what the model got wrong, besides
                reason += f" (and the reply was refused too: {verdict.reason.replace('; ' + CAN_DO, '')})"
            reason += f"; {CAN_DO}"
            verdict = ToolVerdict(False, verdict.call, reason, verdict.notes, verdict.text)
        if not verdict.accepted:
            log.warning("tool call refused: %s%s", verdict.reason,
                        f" (call {verdict.call.signature()})" if verdict.call else "")
        return verdict
