"""The colour and kind a text names: the user's words, or a model's open answer about a crop.

Why: a yes/no answer can be an echo. A model asked "is this the red ball?" tends to agree
with the question (POPE's yes-bias, ``../shared/VLM_FIGURES.md`` section 2), so the
missions also ask an open question that names nothing ("what is this object?") and compare
what the answer says with what the user said (``perception.vlm.evidence``). Both texts are
read with the project's one vocabulary, ``perception.vocabulary`` (its colour words, its
kind phrases and plurals, the rule memory recall and the commander read descriptions by):

* **The query** is read by ``perception.vocabulary.described_attributes``: the colours and
  kind of its head ("the red ball near the box" asks for a red ball). A head that names no
  known kind has a *head noun* instead: its last word that is no colour or size ("the
  kettle near the sofa" -> ``kettle``), matched as a word.
* **An answer** may be a sentence that describes several things, negates some and hedges.
  Words after a negation are dropped up to the end of the clause ("not a red ball but a
  blue one" names blue); hedges ("I can't tell", "not sure", "unknown") mark it hedged. Its
  *main* object is the first kind it names (of adjacent kinds the last, as English compounds
  go: "a toy ball" is a ball), with the colours written just before that kind ("dark blue
  and white ball"); when none are, the colours that belong to no other kind ("It is a
  ball. It is blue."). "orange" is the fruit only as "an orange" on its own; elsewhere a
  colour. The ``-ish`` forms of colours (:data:`EXTRA_COLOURS`) are read too.

The readers are pure functions of text, so the rule can be tested on real answers without a
model, a robot or a tree.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Optional, Sequence

from perception.vocabulary import (COLOUR_WORDS, FILLER, HEAD_ENDS, KIND_PHRASES, SIZE_WORDS, described_attributes,
                                   singular)

#: Colour words models write that the vocabulary does not list, and the basic colour each names.
EXTRA_COLOURS: dict[str, str] = {
    "reddish": "red", "orangish": "orange", "orangey": "orange", "yellowish": "yellow", "greenish": "green",
    "bluish": "blue", "blueish": "blue", "purplish": "purple", "pinkish": "pink", "brownish": "brown",
    "greyish": "grey", "grayish": "grey", "whitish": "white", "blackish": "black",
}
#: Every colour word read here, mapped to its basic colour.
COLOURS: dict[str, str] = {**COLOUR_WORDS, **EXTRA_COLOURS}

#: Words that say the model does not know (an answer with one of them is hedged).
HEDGES = frozenset({"unknown", "unsure", "unclear", "sorry", "cannot", "cant", "couldnt", "unable", "uncertain",
                    "unidentifiable", "indistinct", "ambiguous", "impossible"})
#: Word pairs that hedge ("not sure", "hard to say", "don't know", ...), after tokenising.
HEDGE_PAIRS = frozenset({("not", "sure"), ("hard", "to"), ("difficult", "to"), ("no", "idea"), ("dont", "know"),
                         ("not", "clear"), ("too", "far"), ("too", "small"), ("too", "blurry")})
#: Words that negate what follows, up to the end of the clause.
NEGATIONS = frozenset({"not", "no", "never", "neither", "nor", "without", "isnt", "arent", "wasnt", "doesnt",
                       "dont", "nothing"})
#: Words that end a clause (and so a negation's reach).
CLAUSE_ENDS = frozenset({"but", "rather", "instead", "though", "although", "however", "it", "its", "this"})
#: Words between a colour and the kind it belongs to ("dark blue", "red and white", "shiny red plastic").
MODIFIERS = frozenset({"and", "or", "dark", "light", "bright", "pale", "deep", "shiny", "matte", "glossy", "round",
                       "plastic", "rubber", "metal", "metallic", "ceramic", "striped", "solid", "colored",
                       "coloured", "a", "an", "the", "sport", "mostly", "mainly", "very"}) | frozenset(SIZE_WORDS)
#: Words of a query's head that name no kind ("the red thing", "something blue").
NOT_A_HEAD = frozenset({"thing", "object", "something", "item", "one", "it", "there", "here", "colour", "color",
                        "coloured", "colored", "bright", "dark", "light", "round", "shiny"})

_TOKEN = re.compile(r"[a-z0-9]+|[.,;:!?()\n]")
_PUNCTUATION = frozenset(".,;:!?()\n")
_LONGEST_KIND = max(len(p) for p in KIND_PHRASES)


def tokens(text: str) -> list[str]:
    """Lower-case singular words and clause punctuation of ``text``, in order (apostrophes
    dropped as ``perception.vocabulary`` drops them: "can't" -> "cant")."""
    plain = text[:4000].lower().replace("'", "").replace("\u2019", "")
    return [t if t in _PUNCTUATION else singular(t) for t in _TOKEN.findall(plain)]


@dataclass(frozen=True)
class Mention:
    """A kind named in a text: where (token indices), and the kind."""

    start: int
    end: int
    kind: str


def kind_mentions(words: Sequence[str]) -> list[Mention]:
    """Every kind phrase in ``words``, longest match first, left to right; "orange" only as
    the fruit ("an orange" with no kind after it)."""
    out, i = [], 0
    while i < len(words):
        for n in range(min(_LONGEST_KIND, len(words) - i), 0, -1):
            kind = KIND_PHRASES.get(tuple(words[i:i + n]))
            if kind is not None:
                out.append(Mention(i, i + n, kind))
                i += n
                break
        else:
            i += 1
    kept = []
    for k, m in enumerate(out):
        if m.kind in COLOURS:
            follows = k + 1 < len(out) and out[k + 1].start == m.end
            article = m.start > 0 and words[m.start - 1] in ("a", "an", "the")
            if follows or not article:
                continue  # a colour here ("an orange ball", "it is orange")
        kept.append(m)
    return kept


def drop_negated(words: Sequence[str]) -> list[str]:
    """``words`` with what a negation covers replaced by ``""`` (up to the end of its clause)."""
    out, negated = [], False
    for word in words:
        if word in NEGATIONS:
            negated = True
            out.append("")
            continue
        if word in _PUNCTUATION or word in CLAUSE_ENDS:
            negated = False
        out.append("" if negated else word)
    return out


def hedged(words: Sequence[str]) -> bool:
    """Whether the words say the model does not know."""
    return any(w in HEDGES for w in words) or any(pair in HEDGE_PAIRS for pair in zip(words, words[1:]))


@dataclass(frozen=True)
class Attributes:
    """What a text says about one object.

    Args:
        colours: the basic colours named for it.
        kind: the kind named (a kind of ``perception.vocabulary``), or None.
        head: for a query that names no known kind, its head noun (singular); else "".
        hedged: the text says the model does not know.
        words: every word of the text, singular, negated words left out.
    """

    colours: frozenset[str] = frozenset()
    kind: Optional[str] = None
    head: str = ""
    hedged: bool = False
    words: frozenset[str] = frozenset()

    @property
    def empty(self) -> bool:
        """Nothing to compare: no colour, no kind, no head noun."""
        return not self.colours and self.kind is None and not self.head

    def summary(self) -> str:
        """The attributes in a few words ("blue sports ball", "red ?")."""
        return " ".join(sorted(self.colours) + [self.kind or self.head or "?"])


def _attached_colours(words: Sequence[str], start: int) -> set[str]:
    """Colours written just before the kind at ``start``, through modifiers ("dark blue and white ball")."""
    found: set[str] = set()
    i = start - 1
    while i >= 0 and (words[i] in COLOURS or words[i] in MODIFIERS):
        if words[i] in COLOURS:
            found.add(COLOURS[words[i]])
        i -= 1
    return found


def read_answer(text: str) -> Attributes:
    """The main object an answer describes (see the module rule).

    Args:
        text: free text (a sentence, a caption, one field's value).

    Returns:
        Its :class:`Attributes` (``head`` is always "": an answer's kind must be a known one
        to count, or the query's head noun must be among its ``words``).
    """
    raw = tokens(text)
    words = drop_negated(raw)
    content = frozenset(w for w in words if w and w not in _PUNCTUATION)
    mentions = kind_mentions(words)
    if not mentions:
        return Attributes(frozenset(COLOURS[w] for w in words if w in COLOURS), None, "", hedged(raw), content)
    main = 0
    while main + 1 < len(mentions) and mentions[main + 1].start == mentions[main].end:
        main += 1  # "a toy ball", "a glass bottle": the last of adjacent kinds is the head
    first = mentions[0].start
    colours = _attached_colours(words, first)
    if not colours:
        taken = {i for m in mentions for i in range(m.start, m.end)}
        for m in mentions:
            j = m.start - 1
            while j >= 0 and (words[j] in COLOURS or words[j] in MODIFIERS):
                taken.add(j)
                j -= 1
        colours = {COLOURS[w] for i, w in enumerate(words) if w in COLOURS and i not in taken}
    return Attributes(frozenset(colours), mentions[main].kind, "", hedged(raw), content)


def read_query(query: str) -> Attributes:
    """What the user's words ask for: the colours and kind of their head, or its head noun.

    "red ball" -> red, sports ball; "the crimson sphere" -> red, sports ball; "a kettle near
    the sofa" -> no colour, head ``kettle``; "something blue" -> blue, no kind.
    """
    read = described_attributes(query)
    head_words: list[str] = []
    for word in read.words:
        if word in HEAD_ENDS and head_words:
            break
        head_words.append(word)
    extra = frozenset(EXTRA_COLOURS[w] for w in head_words if w in EXTRA_COLOURS)
    head = ""
    if read.kind is None:
        nouns = [w for w in head_words if w not in COLOURS and w not in SIZE_WORDS and w not in FILLER
                 and w not in NOT_A_HEAD]
        head = nouns[-1] if nouns else ""
    return Attributes(read.colours | extra, read.kind, head, False, frozenset(read.words))
