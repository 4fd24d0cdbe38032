"""The colour and kind a text names: the user's words, or a model's open answer about a crop.

Why: a yes/no answer can be an echo. A model asked "is this the red ball?" tends to agree
with the question (POPE's yes-bias, ``../shared/VLM_FIGURES.md`` section 2), so the
missions also ask an open question that names nothing ("what is this object?") and compare
what the answer says with what the user said. That comparison needs both texts read the
same way, by one small documented rule:

* **Colours** are basic colour names (:data:`COLOUR_WORDS` maps shades and ``-ish`` forms
  to them: crimson is red, navy is blue, pink is purple as the simulated VLM and the scene
  colours have it).
* **Kinds** are object kinds (:data:`KIND_WORDS`: the detector classes with the synonyms of
  ``perception.vocabulary``, and the few kinds only a VLM names); a phrase is matched
  longest first ("tennis ball" before "ball"), plurals reduced to the singular. A query that
  names no known kind has a *head noun* instead: its last content word before a
  preposition ("the kettle near the sofa" -> ``kettle``), matched as a word.
* In an answer, words after a negation are dropped up to the end of the clause ("not a red
  ball but a blue one" names blue), and hedges ("I can't tell", "unknown", "sorry") mark
  the answer as hedged.
* An answer may describe several objects ("a blue ball next to a red cup"): its *main*
  object is the first kind it names, with the colours written just before that kind; when
  none are, the colours that belong to no other kind ("It is a ball. It is blue.").

The readers are pure functions of text, so the rule can be tested on real answers without a
model, a robot or a tree.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Optional, Sequence

from perception.text_similarity import STOP_WORDS
from perception.vocabulary import SYNONYMS

#: Colour words, mapped to the basic colour they name.
COLOUR_WORDS: dict[str, str] = {
    "red": "red", "crimson": "red", "scarlet": "red", "maroon": "red", "reddish": "red", "ruby": "red",
    "cherry": "red",
    "orange": "orange", "amber": "orange", "orangish": "orange", "tangerine": "orange",
    "yellow": "yellow", "golden": "yellow", "gold": "yellow", "yellowish": "yellow", "lemon": "yellow",
    "green": "green", "lime": "green", "emerald": "green", "olive": "green", "greenish": "green",
    "blue": "blue", "navy": "blue", "azure": "blue", "cyan": "blue", "teal": "blue", "bluish": "blue",
    "blueish": "blue", "turquoise": "blue",
    "purple": "purple", "violet": "purple", "magenta": "purple", "pink": "purple", "lilac": "purple",
    "lavender": "purple", "purplish": "purple", "mauve": "purple",
    "white": "white", "ivory": "white", "cream": "white",
    "black": "black",
    "grey": "grey", "gray": "grey", "silver": "grey", "greyish": "grey", "grayish": "grey",
    "brown": "brown", "tan": "brown", "brownish": "brown", "chocolate": "brown",
}

#: Kind words and phrases beyond ``perception.vocabulary.SYNONYMS``, mapped to the kind they name.
EXTRA_KINDS: dict[str, str] = {
    "sphere": "sports ball", "orb": "sports ball", "globe": "sports ball", "soccer": "sports ball",
    "mug": "cup", "teacup": "cup",
    "luggage": "suitcase", "trolley": "suitcase",
    "fire extinguisher": "fire extinguisher", "extinguisher": "fire extinguisher",
    "traffic cone": "traffic cone", "cone": "traffic cone", "pylon": "traffic cone",
}


def _kind_table() -> dict[tuple[str, ...], str]:
    table: dict[tuple[str, ...], str] = {}
    for kind, synonyms in SYNONYMS.items():
        for phrase in (kind,) + synonyms:
            table[tuple(singular(w) for w in phrase.split())] = kind
    for phrase, kind in EXTRA_KINDS.items():
        table[tuple(singular(w) for w in phrase.split())] = kind
    return table


#: Words that say the model does not know (an answer with one of them is hedged).
HEDGES = frozenset({"unknown", "unsure", "unclear", "sorry", "cannot", "unable", "uncertain", "unidentifiable",
                    "indistinct", "ambiguous", "impossible"})
#: Word pairs that hedge ("can't tell", "not sure", "hard to say", ...), after tokenising.
HEDGE_PAIRS = frozenset({("can", "t"), ("couldn", "t"), ("not", "sure"), ("hard", "to"), ("difficult", "to"),
                         ("no", "idea"), ("t", "know"), ("not", "clear"), ("too", "far"), ("too", "small")})
#: Words that negate what follows, up to the end of the clause.
NEGATIONS = frozenset({"not", "no", "never", "neither", "nor", "without", "isn", "aren", "wasn", "doesn",
                       "nothing"})
#: Words that end a clause (and so a negation's reach).
CLAUSE_ENDS = frozenset({"but", "rather", "instead", "though", "although", "however", "it", "its", "this"})
#: Words between a colour and the kind it belongs to ("dark blue", "red and white", "shiny red plastic").
MODIFIERS = frozenset({"and", "or", "dark", "light", "bright", "pale", "deep", "shiny", "matte", "glossy",
                       "small", "large", "big", "little", "tiny", "round", "plastic", "rubber", "metal",
                       "ceramic", "glass", "toy", "striped", "solid", "colored", "coloured", "ish", "a", "an",
                       "the", "sports", "mostly", "mainly", "very"})
#: Words that end a query's head-noun span ("the kettle near the sofa" -> "the kettle").
PREPOSITIONS = frozenset({"near", "on", "by", "in", "at", "next", "beside", "behind", "under", "from", "with",
                          "of", "left", "right", "inside", "above", "below", "against", "to", "that", "which",
                          "who"})
#: Content words that name no kind ("the red thing", "something blue").
NOT_A_KIND = frozenset({"thing", "object", "something", "item", "one", "it", "my", "your", "our", "there", "here",
                        "over", "colour", "color", "coloured", "colored", "small", "large", "big", "little", "tiny",
                        "bright", "dark", "light", "round", "shiny", "plastic"})

_TOKEN = re.compile(r"[a-z]+|[.,;:!?()\n]")
_PUNCTUATION = frozenset(".,;:!?()\n")


def singular(word: str) -> str:
    """``word`` without a plural ending ("balls" -> "ball", "glasses" -> "glass"), as
    ``perception.text_similarity.lexical_tokens`` strips it."""
    if len(word) > 4 and word.endswith("es") and word[-3] in "sxz":
        return word[:-2]
    if len(word) > 3 and word.endswith("s") and not word.endswith("ss"):
        return word[:-1]
    return word


_KINDS = None


def kind_table() -> dict[tuple[str, ...], str]:
    """Kind phrases (tuples of singular words) -> kind, built once."""
    global _KINDS
    if _KINDS is None:
        _KINDS = _kind_table()
    return _KINDS


def tokens(text: str) -> list[str]:
    """Lower-case words and clause punctuation of ``text``, in order (plurals kept)."""
    return _TOKEN.findall(text.lower()[:4000])


@dataclass(frozen=True)
class Mention:
    """A kind named in a text: where (token index), the kind, and the words that named it."""

    start: int
    end: int
    kind: str
    words: str


def kind_mentions(words: Sequence[str]) -> list[Mention]:
    """Every kind phrase in ``words``, longest match first, left to right."""
    table = kind_table()
    longest = max(len(k) for k in table)
    out, i = [], 0
    single = [singular(w) for w in words]
    while i < len(words):
        for n in range(min(longest, len(words) - i), 0, -1):
            kind = table.get(tuple(single[i:i + n]))
            if kind is not None:
                out.append(Mention(i, i + n, kind, " ".join(words[i:i + n])))
                i += n
                break
        else:
            i += 1
    return out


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
    if any(w in HEDGES for w in words):
        return True
    return any(pair in HEDGE_PAIRS for pair in zip(words, words[1:]))


@dataclass(frozen=True)
class Attributes:
    """What a text says about one object.

    Args:
        colours: the basic colours named for it.
        kind: the kind named (a key of the kind table's values), or None.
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
        """The attributes in a few words ("blue sports ball", "unknown")."""
        parts = sorted(self.colours) + [self.kind or self.head or "?"]
        return " ".join(parts)


def _colours(words: Sequence[str]) -> set[str]:
    return {COLOUR_WORDS[w] for w in words if w in COLOUR_WORDS}


def _attached_colours(words: Sequence[str], mention: Mention) -> set[str]:
    """Colours written just before a kind, through modifiers ("dark blue and white ball")."""
    found: set[str] = set()
    i = mention.start - 1
    while i >= 0:
        word = words[i]
        if word in COLOUR_WORDS:
            found.add(COLOUR_WORDS[word])
        elif word not in MODIFIERS:
            break
        i -= 1
    return found


def read_answer(text: str) -> Attributes:
    """The main object an answer describes (see the module rule).

    Args:
        text: free text (a sentence, a caption, one field's value).

    Returns:
        Its :class:`Attributes` (``head`` is always "": an answer's kind must be a known one
        to count, or the query's head noun must appear among its ``words``).
    """
    raw = tokens(text)
    words = drop_negated(raw)
    mentions = kind_mentions(words)
    content = frozenset(singular(w) for w in words if w and w not in _PUNCTUATION)
    if not mentions:
        return Attributes(frozenset(_colours(words)), None, "", hedged(raw), content)
    main = mentions[0]
    colours = _attached_colours(words, main)
    if not colours:
        taken = {i for m in mentions for i in range(m.start, m.end)}
        for m in mentions:
            j = m.start - 1
            while j >= 0 and (words[j] in COLOUR_WORDS or words[j] in MODIFIERS):
                taken.add(j)
                j -= 1
        colours = {COLOUR_WORDS[w] for i, w in enumerate(words) if w in COLOUR_WORDS and i not in taken}
    return Attributes(frozenset(colours), main.kind, "", hedged(raw), content)


def read_query(query: str) -> Attributes:
    """What the user's words ask for: their colours, their kind (or head noun).

    "red ball" -> red, sports ball; "the crimson sphere" -> red, sports ball; "a kettle near
    the sofa" -> no colour, head ``kettle``; "something blue" -> blue, no kind.
    """
    words = drop_negated(tokens(query))
    colours = frozenset(_colours(words))
    mentions = kind_mentions(words)
    content = frozenset(singular(w) for w in words if w and w not in _PUNCTUATION)
    if mentions:
        return Attributes(colours, mentions[0].kind, "", False, content)
    span = []
    for word in words:
        if word in PREPOSITIONS or word in _PUNCTUATION:
            if span:
                break
            continue
        span.append(word)
    nouns = [singular(w) for w in span if w and w not in COLOUR_WORDS and w not in STOP_WORDS
             and w not in NOT_A_KIND]
    return Attributes(colours, None, nouns[-1] if nouns else "", False, content)
