"""Evidence a yes/no cannot give: an open question about the crop, whose answer must agree with the query.

Why: asked "is the main object in this image the red ball?", a VLM tends to say yes to what
it is asked about. POPE measures it (``../shared/VLM_FIGURES.md`` section 2): LLaVA-1.5-7B
says "yes" to an absent object in 31 % of adversarial questions, InstructBLIP-13B in 45 %.
Control questions (``perception.vlm.trust``) catch a model that says yes to *everything*,
but not one that says yes only to plausible things: "red ball" on a blue ball passes a
control about a giraffe. What such a model cannot do is *name* the red ball when it is not
asked about it. So every verify question goes with an open question on the same crop,
"what is the main object, what colour?", whose prompt names no colour and no kind (an
acquiescent model has nothing to agree with), asked in a request of its own (no shared
conversation), at the same time (a request more; the answer waits for the slower of the
two). Its answer is read (``perception.vlm.parse_describe``) and compared with the user's
words:

* **agrees**: every colour the query names is named, and the kind it names (or its head
  noun) is the kind named; a "yes" then counts as a yes.
* **disagrees**: the answer names only other colours, or another kind: a "yes" becomes a
  "no" (evidence against), with both answers in its reason.
* **unsure**: the answer is vague (names neither, or not the attribute the query names),
  hedges ("I can't tell"), or could not be read: the "yes" is unusable, and the verify leaf
  asks again on a differently framed crop, a bounded number of times.

A "no" stays a "no" whatever the open answer says, and a rejected verify answer stays
rejected: the open question can only take a "yes" away, never give one.

Where the model's own verdict stands (a "no", or a "yes" the open answer agreed with), its
own reason is read against it too (``perception.vlm.reasons``): a "no" whose reason affirms
the query ("It looks like a red sports ball.") or a "yes" whose reason names only another
colour or kind is unsure, like an unsure open answer: asked again, never an opinion.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, replace
from typing import Optional, Union

from perception.vlm.answers import DescribeAnswer, VerifyAnswer, verify_rejection
from perception.vlm.attributes import Attributes, read_query
from perception.vlm.pending import PairedAnswer, PendingAnswer, VlmStats
from perception.vlm.reasons import unsure_if_contradicted


class Agreement(enum.Enum):
    """What an open answer says about the user's words."""

    AGREES = "agrees"
    DISAGREES = "disagrees"
    UNSURE = "unsure"


@dataclass(frozen=True)
class Evidence:
    """An open answer compared with the query: the agreement and why, in words."""

    agreement: Agreement
    reason: str


def _colour_check(want: frozenset[str], said: frozenset[str]) -> tuple[Agreement, str]:
    if not want:
        return Agreement.AGREES, ""
    if not said:
        return Agreement.UNSURE, "names no colour"
    if want <= said:
        return Agreement.AGREES, ""
    if not want & said:
        return Agreement.DISAGREES, f"says {'/'.join(sorted(said))}, not {'/'.join(sorted(want))}"
    return Agreement.UNSURE, f"names {'/'.join(sorted(said))}, only some of {'/'.join(sorted(want))}"


def _kind_check(want: Attributes, said: Attributes) -> tuple[Agreement, str]:
    if want.kind is not None:
        if said.kind is None:
            return Agreement.UNSURE, "names no kind"
        if said.kind == want.kind:
            return Agreement.AGREES, ""
        return Agreement.DISAGREES, f"says {said.kind}, not {want.kind}"
    if want.head:
        if want.head in said.words:
            return Agreement.AGREES, ""
        if said.kind is not None:
            return Agreement.DISAGREES, f"says {said.kind}, not {want.head}"
        return Agreement.UNSURE, f"does not name {want.head!r}"
    return Agreement.AGREES, ""


def agreement(query: Union[str, Attributes], said: Attributes) -> Evidence:
    """Whether what an open answer ``said`` agrees with the user's words (see the module rule).

    Args:
        query: the user's words, or :func:`perception.vlm.attributes.read_query` of them.
        said: what the open answer named for the main object.

    Returns:
        The :class:`Evidence`. A query that names no colour, no known kind and no head noun
        ("that thing") can be confirmed by nothing: unsure.
    """
    want = read_query(query) if isinstance(query, str) else query
    if want.empty:
        return Evidence(Agreement.UNSURE, "the query names no colour or kind an answer could confirm")
    if said.hedged:
        return Evidence(Agreement.UNSURE, "the answer hedges")
    checks = [_colour_check(want.colours, said.colours), _kind_check(want, said)]
    against = [why for verdict, why in checks if verdict is Agreement.DISAGREES]
    if against:
        return Evidence(Agreement.DISAGREES, "; ".join(against))
    unsure = [why for verdict, why in checks if verdict is Agreement.UNSURE]
    if unsure:
        return Evidence(Agreement.UNSURE, "; ".join(unsure))
    return Evidence(Agreement.AGREES, "")


def named_words(described: DescribeAnswer) -> str:
    """What an open answer named, in a few words ("blue sports ball"), or "" when it named no
    kind or hedged: words a memory can keep (a colour without a kind says what of nothing)."""
    said = described.said
    if described.rejected or said.hedged or said.kind is None:
        return ""
    return said.summary()


def weigh(answer: VerifyAnswer, described: DescribeAnswer, query: str
          ) -> tuple[VerifyAnswer, Optional[Agreement]]:
    """The verify answer once the open answer is weighed in (see the module rule).

    Returns:
        ``(answer, agreement)``: a "yes" kept (agrees), turned into a "no" (disagrees) or
        into a rejection (unsure or unreadable); a "no" or a rejection unchanged, with
        agreement None (nothing was weighed).
    """
    if answer.rejected or not answer.match:
        return answer, None
    if described.rejected:
        return verify_rejection(f"unsure: the open answer could not be read ({described.rejected})",
                                answer.text), Agreement.UNSURE
    said = described.said
    evidence = agreement(query, said)
    named = f"asked what it is, it said {described.text.strip()[:80]!r}"
    if evidence.agreement is Agreement.AGREES:
        return VerifyAnswer(match=True, confidence=answer.confidence, reason=f"{answer.reason} ({named})"[:500],
                            text=answer.text), Agreement.AGREES
    if evidence.agreement is Agreement.DISAGREES:
        return VerifyAnswer(match=False, confidence=answer.confidence,
                            reason=f"said yes, but {named}: {evidence.reason}"[:500],
                            text=answer.text), Agreement.DISAGREES
    return verify_rejection(f"unsure: said yes, but {named}: {evidence.reason}"[:500], answer.text), Agreement.UNSURE


class EvidencedAnswer(PairedAnswer):
    """A verify answer paired with the open question on the same crop.

    ``poll()`` is ``None`` until both answers are in (they run concurrently), then the verify
    answer as :func:`weigh` leaves it.

    Args:
        main: the verify question.
        described: the open question.
        query: the user's words.
        stats: counters to update (``open_questions``, ``open_disagreed``, ``open_unsure``,
            ``self_contradicted``, and a rejection when an answer became unusable).
    """

    def __init__(self, main: PendingAnswer, described: PendingAnswer, query: str, stats: VlmStats) -> None:
        super().__init__(main, described)
        self._query = query
        self._stats = stats

    def combine(self, main, described):
        """The verify answer weighed by the open answer, carrying what the open answer named."""
        named = named_words(described)
        answer = self._weighed(main, described)
        return replace(answer, named=named) if named else answer

    def _weighed(self, main, described):
        answer, verdict = weigh(main, described, self._query)
        if answer.ok and answer.match == main.match:  # the model's own verdict stands: does its own reason?
            unsure = unsure_if_contradicted(main, self._query)
            if unsure is not None:
                self._stats.self_contradicted += 1
                self._stats.reject(unsure.rejected)
                return unsure
        if verdict is Agreement.DISAGREES:
            self._stats.open_disagreed += 1
        elif verdict is Agreement.UNSURE:
            self._stats.open_unsure += 1
            self._stats.reject(answer.rejected)
        return answer
