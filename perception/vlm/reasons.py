"""A verify answer's reason read against its own verdict: a "no" that names the target is no "no".

Why: a VLM asked "is this the red ball?" sometimes answers ``{"match": false, "reason": "It
looks like a red sports ball."}``: its verdict says no, its own words say yes. Real models
do it (the verdict token is sampled before the explanation, and they do not go back), and a
mission that files such a "no" as an opinion against the target rejects the real ball on the
model's slip. So the reason is read with the same vocabulary the open question is read by
(``perception.vlm.attributes``) and compared with the user's words:

* a **"no"** contradicts itself when its reason *affirms* the query: it names every colour
  the query names and no other, the query's kind (or its head noun) and no other kind but
  those the query names, every word of the query's relation ("near the box"), and nothing
  that sets something against it: no negation ("not", "isn't", "no red ball"), no contrast
  ("but", "rather than", "instead of", "unlike", "different"), no look-alike ("resembles",
  "similar to", "a drawing of"), no supposition ("might", "probably") and no hedge ("too far
  to tell"). A leading "No," repeats the verdict and is no negation. The rule is strict on
  purpose: a "no" read as contradicted only costs a question again, but a "no" whose reason
  only *mentions* the target ("a red ball beside a blue box") is left as it was said.
* a **"yes"** contradicts itself when its reason, negated words left out, names colours and
  only other ones than the query's, or kinds and only other ones ("It looks like a red cup"
  for the red ball).
* anything else is **consistent**, an empty or vague reason included: it says nothing, so
  nothing contradicts the verdict.

An answer that contradicts itself is *unsure*, neither for nor against the candidate: it
becomes a rejection beginning ``"unsure:"``, which the verify leaf asks again on a
differently framed crop a bounded number of times, as it does an unsure open answer
(``perception.vlm.evidence``). The readers are pure functions of text.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from functools import lru_cache
from typing import Optional, Sequence

from perception.vlm.answers import VerifyAnswer, verify_rejection
from perception.vlm.attributes import (COLOURS, NEGATIONS, Attributes, drop_negated, hedged, kind_mentions,
                                       read_query, tokens)
from perception.vocabulary import HEAD_ENDS, described_attributes

#: Phrases that set what follows against the query, read as a negation up to the end of the clause.
CONTRAST_PHRASES: tuple[tuple[str, ...], ...] = (
    ("rather", "than"), ("instead", "of"), ("other", "than"), ("as", "opposed", "to"), ("different", "from"),
    ("apart", "from"), ("unlike",), ("except",), ("excluding",),
)
#: Words by which a reason contrasts or qualifies what it names ("a red ball, but too small").
CONTRASTS = frozenset({"but", "however", "although", "though", "whereas", "yet", "instead", "rather", "unlike",
                       "except", "different", "differ", "another", "other", "only", "partly", "partially"})
#: Words by which a reason says the crop shows something *like* the query, not the query itself.
LOOKALIKES = frozenset({"similar", "resemble", "resembling", "lookalike", "mistaken", "imitation", "replica",
                        "drawing", "painting", "poster", "reflection", "sticker", "print", "fake"})
#: Words by which a reason only supposes what it names ("it might be a red ball"): no affirmation.
SUPPOSITIONS = frozenset({"might", "maybe", "perhaps", "possibly", "could", "probably", "likely", "seem", "seems"})
_PUNCTUATION = frozenset(".,;:!?()\n")


class Consistency(enum.Enum):
    """What a reason says about its own verdict."""

    CONSISTENT = "consistent"
    CONTRADICTS = "contradicts"


@dataclass(frozen=True)
class ReasonReading:
    """A verify answer's reason read against its verdict: consistent or not, and why in words."""

    consistency: Consistency
    why: str = ""

    @property
    def contradicts(self) -> bool:
        return self.consistency is Consistency.CONTRADICTS


@dataclass(frozen=True)
class _Wanted:
    """The query as the reason is compared with it."""

    attributes: Attributes
    kinds: frozenset[str]      # every kind the query names, its relation's included
    relation: tuple[str, ...]  # the query's words from the first relation word on ("near", "box")


@lru_cache(maxsize=64)
def _wanted(query: str) -> _Wanted:
    read = described_attributes(query)
    cut = next((i for i, w in enumerate(read.words) if w in HEAD_ENDS and i > 0), len(read.words))
    return _Wanted(read_query(query), frozenset(read.kinds), tuple(read.words[cut:]))


def _with_contrasts_as_negations(words: Sequence[str]) -> list[str]:
    """``words`` with each contrast phrase ("rather than") turned into "not" (and blanks)."""
    out, i = [], 0
    while i < len(words):
        for phrase in CONTRAST_PHRASES:
            if tuple(words[i:i + len(phrase)]) == phrase:
                out.extend(["not"] + [""] * (len(phrase) - 1))
                i += len(phrase)
                break
        else:
            out.append(words[i])
            i += 1
    return out


def _without_echoed_verdict(raw: list[str]) -> list[str]:
    """``raw`` without a leading "no," or "yes." that repeats the verdict ("No, it is blue"); a "no"
    followed by a word is a negation and stays ("no red ball is here")."""
    if len(raw) >= 2 and raw[0] in ("no", "yes") and raw[1] in _PUNCTUATION:
        return raw[2:]
    return raw


def _named(words: Sequence[str]) -> tuple[frozenset[str], frozenset[str]]:
    """``(colours, kinds)`` every word of ``words`` names ("an orange" on its own is the fruit)."""
    mentions = kind_mentions(words)
    fruit = {m.start for m in mentions if m.kind in COLOURS}
    colours = frozenset(COLOURS[w] for i, w in enumerate(words) if w in COLOURS and i not in fruit)
    return colours, frozenset(m.kind for m in mentions)


def _no_contradicts(raw: list[str], want: _Wanted, query_text: str) -> ReasonReading:
    query = want.attributes
    if any(w in NEGATIONS or w in CONTRASTS or w in LOOKALIKES for w in raw):
        return ReasonReading(Consistency.CONSISTENT, "sets something against the query")
    if any(w in SUPPOSITIONS for w in raw):
        return ReasonReading(Consistency.CONSISTENT, "only supposes")
    colours, kinds = _named(raw)
    words = frozenset(raw)
    if query.colours and colours != query.colours:
        return ReasonReading(Consistency.CONSISTENT, "names other colours or not all")
    if query.kind is not None or query.head:
        named_kind = query.kind in kinds if query.kind is not None else query.head in words
        if not named_kind or not kinds <= want.kinds:
            return ReasonReading(Consistency.CONSISTENT, "does not name the kind alone")
    if not all(w in words for w in want.relation):
        return ReasonReading(Consistency.CONSISTENT, "says nothing of the query's relation")
    return ReasonReading(Consistency.CONTRADICTS, f"said no, but its reason affirms {query_text.strip()[:80]!r}")


def _yes_contradicts(raw: list[str], want: _Wanted) -> ReasonReading:
    query = want.attributes
    words = [w for w in drop_negated(_with_contrasts_as_negations(raw)) if w]
    colours, kinds = _named(words)
    against = []
    if query.colours and colours and not query.colours & colours:
        against.append(f"{'/'.join(sorted(colours))}, not {'/'.join(sorted(query.colours))}")
    if query.kind is not None and kinds and query.kind not in kinds:
        against.append(f"{'/'.join(sorted(kinds))}, not {query.kind}")
    elif query.kind is None and query.head and kinds and query.head not in words:
        against.append(f"{'/'.join(sorted(kinds))}, not {query.head}")
    if not against:
        return ReasonReading(Consistency.CONSISTENT, "")
    return ReasonReading(Consistency.CONTRADICTS, f"said yes, but its reason names {'; '.join(against)}")


def read_reason(match: bool, reason: str, query: str) -> ReasonReading:
    """Whether a verify answer's ``reason`` contradicts its verdict ``match`` (see the module rule).

    Args:
        match: the answer's yes (True) or no (False).
        reason: the model's words about why (a JSON reason field, or the prose after "No.").
        query: the user's words ("red ball", "the kettle near the sofa").

    Returns:
        The :class:`ReasonReading`: CONTRADICTS with why in words, or CONSISTENT (an empty,
        vague or hedged reason, a query that names nothing to compare, a reason that agrees).
    """
    raw = _without_echoed_verdict(tokens(reason or ""))
    if not any(w not in _PUNCTUATION for w in raw):
        return ReasonReading(Consistency.CONSISTENT, "no reason given")
    if hedged(raw):
        return ReasonReading(Consistency.CONSISTENT, "the reason hedges")
    want = _wanted(query)
    if want.attributes.empty:
        return ReasonReading(Consistency.CONSISTENT, "the query names nothing to compare")
    return _yes_contradicts(raw, want) if match else _no_contradicts(raw, want, query)


def unsure_if_contradicted(answer: VerifyAnswer, query: str) -> Optional[VerifyAnswer]:
    """The unsure rejection an accepted verify answer becomes when its reason contradicts it, else None.

    Args:
        answer: a parsed verify answer (a rejection is left alone: None).
        query: the user's words.

    Returns:
        A rejection whose reason begins ``"unsure:"`` and quotes the model's words, or None.
    """
    if answer.rejected:
        return None
    reading = read_reason(answer.match, answer.reason, query)
    if not reading.contradicts:
        return None
    return verify_rejection(f"unsure: {reading.why} ({answer.reason.strip()[:80]!r})"[:500], answer.text)
