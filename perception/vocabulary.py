"""From a user's words to what they name: the detector's class, and the object's kind, colour and size.

Why: the sequential and parallel patterns need a YOLO class to look for ("the red ball" ->
``sports ball``) while the VLM judges the rest of the description. The rule is small and
documented, so a user can predict it:

    A query maps to the first detector class (in the detector's own order) whose name, or
    one of its synonyms below, appears in the query as whole words. No match means the
    query is outside the detector's vocabulary: missions then fall back to VLM locate.

Spatial memory (``perception.memory.attributes``) and the commander's validation
(``perception.llm.feasibility``) also need what a description says about its object: the
kind and the attributes a camera can check. :func:`described_attributes` reads them by the
second rule below, from word tables a person can read and extend (:data:`COLOUR_WORDS`,
:data:`SIZE_WORDS`, :data:`COCO_CLASSES`, :data:`OTHER_KINDS`, :data:`KIND_SYNONYMS`).
Both rules read English words only.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from functools import lru_cache
from typing import Optional, Sequence

#: Synonyms per COCO class name (classes not listed match by their own name only).
SYNONYMS: dict[str, tuple[str, ...]] = {
    "sports ball": ("ball", "football", "soccer ball", "basketball", "tennis ball", "volleyball", "baseball"),
    "bottle": ("bottle", "water bottle", "flask"),
    "cup": ("cup", "mug", "beaker"),
    "suitcase": ("suitcase", "luggage", "trolley case"),
    "person": ("person", "man", "woman", "child", "kid", "people", "human", "boy", "girl"),
    "chair": ("chair", "seat", "stool"),
    "backpack": ("backpack", "rucksack"),
    "dog": ("dog", "puppy"),
    "cat": ("cat", "kitten"),
}


def _words(text: str) -> str:
    return " " + " ".join(re.findall(r"[a-z0-9]+", text.lower())) + " "


def detector_class_for(query: str, class_names: Sequence[str]) -> Optional[str]:
    """The detector class a query refers to, or ``None`` when it names none (see the module rule).

    Args:
        query: the user's description ("the red ball").
        class_names: the detector's classes, in its order.

    Returns:
        One of ``class_names``, or ``None``.
    """
    words = _words(query)
    for cls in class_names:
        for name in (cls,) + SYNONYMS.get(cls, ()):
            if _words(name) in words:
                return cls
    return None


# --------------------------------------------------------------------------- what a description names
#
# Memory recall and the commander read a description as its object's kind and the attributes
# a camera can check: colour and size. The rule, small enough to predict:
#
#     Lower-case the words (letters and digits), make plurals singular ("balls" -> "ball",
#     "boxes" -> "box", "people" -> "person"). The *head* is the words before the first
#     preposition or "wearing"/"holding" ("the person in the blue shirt" -> "person"); the
#     rest describes something else. Colour and size words map to a basic colour (the
#     eleven basic colour terms: "crimson" -> red) and a size (small, medium, large), in the
#     head and in the rest apart. The kind is the last kind named in the head (the longest
#     phrase first: "red sports ball" -> sports ball, "tennis ball" -> sports ball, "mug" ->
#     cup); "orange" ends a head as the fruit and is a colour anywhere else.

#: Colour words, each mapped to the basic colour term it names (Berlin and Kay's eleven).
COLOUR_WORDS: dict[str, str] = {
    "red": "red", "crimson": "red", "scarlet": "red", "maroon": "red", "ruby": "red", "cherry": "red",
    "orange": "orange", "amber": "orange", "tangerine": "orange",
    "yellow": "yellow", "gold": "yellow", "golden": "yellow", "lemon": "yellow", "mustard": "yellow",
    "green": "green", "lime": "green", "emerald": "green", "olive": "green", "jade": "green",
    "blue": "blue", "navy": "blue", "azure": "blue", "cyan": "blue", "teal": "blue", "turquoise": "blue",
    "cobalt": "blue", "sapphire": "blue",
    "purple": "purple", "violet": "purple", "magenta": "purple", "lilac": "purple", "lavender": "purple",
    "indigo": "purple", "mauve": "purple",
    "pink": "pink", "rose": "pink", "salmon": "pink", "fuchsia": "pink",
    "brown": "brown", "tan": "brown", "beige": "brown", "khaki": "brown", "chocolate": "brown",
    "white": "white", "ivory": "white", "cream": "white",
    "black": "black", "ebony": "black", "jet": "black",
    "grey": "grey", "gray": "grey", "silver": "grey", "charcoal": "grey",
}

#: Size words, each mapped to the size it names.
SIZE_WORDS: dict[str, str] = {
    "small": "small", "little": "small", "tiny": "small", "mini": "small", "miniature": "small", "smaller": "small",
    "smallest": "small", "medium": "medium", "big": "large", "large": "large", "huge": "large", "giant": "large",
    "bigger": "large", "biggest": "large", "larger": "large", "largest": "large", "enormous": "large",
}

#: The 80 COCO classes: the vocabulary of the YOLO models this project ships and loads.
COCO_CLASSES: tuple[str, ...] = (
    "person", "bicycle", "car", "motorcycle", "airplane", "bus", "train", "truck", "boat", "traffic light",
    "fire hydrant", "stop sign", "parking meter", "bench", "bird", "cat", "dog", "horse", "sheep", "cow",
    "elephant", "bear", "zebra", "giraffe", "backpack", "umbrella", "handbag", "tie", "suitcase", "frisbee",
    "skis", "snowboard", "sports ball", "kite", "baseball bat", "baseball glove", "skateboard", "surfboard",
    "tennis racket", "bottle", "wine glass", "cup", "fork", "knife", "spoon", "bowl", "banana", "apple",
    "sandwich", "orange", "broccoli", "carrot", "hot dog", "pizza", "donut", "cake", "chair", "couch",
    "potted plant", "bed", "dining table", "toilet", "tv", "laptop", "mouse", "remote", "keyboard",
    "cell phone", "microwave", "oven", "toaster", "sink", "refrigerator", "book", "clock", "vase", "scissors",
    "teddy bear", "hair drier", "toothbrush",
)

#: Kinds besides the COCO classes, with their other names: what only a VLM finds (the simulated
#: world's fire extinguisher and traffic cone) and the things of a room or a lab people name.
OTHER_KINDS: dict[str, tuple[str, ...]] = {
    "fire extinguisher": ("extinguisher",), "traffic cone": ("cone", "pylon", "safety cone"),
    "box": ("crate", "carton", "cardboard box", "package", "parcel"), "door": ("doorway", "gate"),
    "table": ("desk", "workbench"), "shelf": ("shelves", "bookshelf", "bookcase", "rack"),
    "cabinet": ("cupboard", "locker", "drawer", "wardrobe", "closet"), "lamp": ("lantern", "torch"),
    "window": (), "wall": (), "stairs": ("staircase", "step", "steps"), "robot": ("drone",),
    "can": ("tin", "soda can"), "jar": (), "bin": ("trash can", "dustbin", "wastebasket", "bucket", "basket"),
    "bag": ("sack", "tote", "purse"), "pen": ("pencil", "marker"), "shoe": ("boot", "sneaker", "slipper"),
    "hat": ("helmet", "beanie"), "shirt": ("jacket", "coat", "sweater", "hoodie", "jumper"), "toy": ("doll",),
    "tool": ("hammer", "screwdriver", "wrench", "drill", "spanner"), "glass": ("tumbler",),
    "plate": ("dish", "tray"), "pillow": ("cushion",), "towel": ("cloth", "rag"), "fan": (), "monitor": ("screen",),
    "phone": ("smartphone", "mobile"), "key": ("keys",), "wallet": (), "sign": ("signpost", "label"),
    "picture": ("painting", "poster", "photo", "frame"),
    "pipe": ("hose", "cable"), "pallet": (), "barrel": ("drum",), "tire": ("tyre", "wheel"),
}

#: Other names of a kind, for reading descriptions only (the detector-class rule above does
#: not use them, so they change no mission's pattern).
KIND_SYNONYMS: dict[str, tuple[str, ...]] = {
    "sports ball": ("sphere", "orb"), "person": ("guy", "lady", "worker", "someone", "somebody", "baby"),
    "tv": ("television",), "couch": ("sofa",), "refrigerator": ("fridge", "freezer"), "potted plant": ("plant",),
    "dining table": (), "cell phone": ("mobile phone",), "motorcycle": ("motorbike",), "airplane": ("plane",),
    "bicycle": ("bike",), "donut": ("doughnut",), "mouse": ("computer mouse",), "remote": ("remote control",),
    "wine glass": ("goblet",), "hair drier": ("hair dryer", "hairdryer"),
    "suitcase": ("travel bag", "trolley", "luggage bag"),
}

#: Words that end a description's head: what follows describes something else.
HEAD_ENDS = frozenset({"in", "on", "at", "near", "by", "under", "below", "beneath", "above", "over", "behind",
                       "beside", "besides", "next", "with", "without", "from", "inside", "outside", "of", "into",
                       "onto", "to", "toward", "towards", "between", "against", "across", "around", "wearing",
                       "holding", "carrying", "where", "when"})

#: Words of no meaning for a description's attributes.
FILLER = frozenset({"the", "a", "an", "my", "your", "our", "his", "her", "their", "its", "that", "this", "these",
                    "those", "some", "any", "please", "and", "or", "is", "are", "which", "who"})

_IRREGULAR_PLURALS = {"people": "person", "men": "man", "women": "woman", "children": "child", "knives": "knife",
                      "mice": "mouse", "shelves": "shelf", "boxes": "box", "glasses": "glass", "dishes": "dish",
                      "benches": "bench", "sandwiches": "sandwich", "stairs": "stairs", "scissors": "scissors",
                      "skis": "skis", "keys": "key", "buses": "bus", "steps": "step"}


def singular(word: str) -> str:
    """A word's singular, by the plain English rules (and a few irregular plurals)."""
    if word in _IRREGULAR_PLURALS:
        return _IRREGULAR_PLURALS[word]
    if len(word) > 4 and word.endswith("ies"):
        return word[:-3] + "y"
    if len(word) > 4 and word.endswith("es") and word[-3] in "sxz" and not word.endswith("ses"):
        return word[:-2]
    if len(word) > 3 and word.endswith("s") and not word.endswith(("ss", "us", "is")):
        return word[:-1]
    return word


def description_words(text: str) -> tuple[str, ...]:
    """The words of a description, lower case and singular, apostrophes dropped ("don't" -> "dont")."""
    return tuple(singular(w) for w in re.findall(r"[a-z0-9]+", text.lower().replace("'", "").replace("\u2019", "")))


def _kind_phrases() -> dict[tuple[str, ...], str]:
    names: dict[str, set[str]] = {}
    for kind in COCO_CLASSES + tuple(OTHER_KINDS):
        names.setdefault(kind, {kind})
    for table in (SYNONYMS, OTHER_KINDS, KIND_SYNONYMS):
        for kind, others in table.items():
            names.setdefault(kind, {kind}).update(others)
    phrases = {}
    for kind, words in names.items():
        for name in sorted(words):
            phrases.setdefault(description_words(name), kind)
    return phrases


#: Every phrase (as singular words) that names a kind, and the kind it names.
KIND_PHRASES: dict[tuple[str, ...], str] = _kind_phrases()
_LONGEST_KIND = max(len(p) for p in KIND_PHRASES)


@dataclass(frozen=True)
class DescribedAttributes:
    """What a description names, read by the rule above.

    Attributes:
        kind: the kind of the head (``"sports ball"``), or None when the head names none.
        colours: the basic colours the head names.
        sizes: the sizes the head names.
        other_colours: the colours named after the head ("in the blue shirt").
        other_sizes: the sizes named after the head.
        kinds: every kind named anywhere.
        words: the description's words (singular), filler dropped.
    """

    kind: Optional[str]
    colours: frozenset[str]
    sizes: frozenset[str]
    other_colours: frozenset[str]
    other_sizes: frozenset[str]
    kinds: frozenset[str]
    words: tuple[str, ...]


def _kinds_in(words: Sequence[str]) -> list[tuple[int, int, str]]:
    """``(start, end, kind)`` of the kind phrases in ``words``, longest first, not overlapping."""
    found, i = [], 0
    while i < len(words):
        for n in range(min(_LONGEST_KIND, len(words) - i), 0, -1):
            kind = KIND_PHRASES.get(tuple(words[i:i + n]))
            if kind is not None:
                found.append((i, i + n, kind))
                i += n
                break
        else:
            i += 1
    return found


def _read_part(part: Sequence[str]) -> tuple[list[tuple[int, int, str]], frozenset[str], frozenset[str]]:
    """``(kind phrases, colours, sizes)`` of a head or of the rest of a description."""
    kinds = _kinds_in(part)
    plain = any(k not in COLOUR_WORDS for _, _, k in kinds)
    # "orange" is the fruit where it ends the part and nothing else there is a kind; a colour elsewhere.
    kinds = [(i, j, k) for i, j, k in kinds if k not in COLOUR_WORDS or (j == len(part) and not plain)]
    taken = {n for i, j, _ in kinds for n in range(i, j)}
    colours = frozenset(COLOUR_WORDS[w] for n, w in enumerate(part) if w in COLOUR_WORDS and n not in taken)
    return kinds, colours, frozenset(SIZE_WORDS[w] for w in part if w in SIZE_WORDS)


@lru_cache(maxsize=4096)
def described_attributes(text: str) -> DescribedAttributes:
    """The kind, colours and sizes ``text`` names (see the rule above)."""
    words = tuple(w for w in description_words(text) if w not in FILLER)
    cut = next((i for i, w in enumerate(words) if w in HEAD_ENDS and i > 0), len(words))
    head_kinds, colours, sizes = _read_part(words[:cut])
    rest_kinds, other_colours, other_sizes = _read_part(words[cut:])
    return DescribedAttributes(kind=head_kinds[-1][2] if head_kinds else None, colours=colours, sizes=sizes,
                               other_colours=other_colours, other_sizes=other_sizes,
                               kinds=frozenset(k for _, _, k in head_kinds + rest_kinds), words=words)
