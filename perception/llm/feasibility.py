"""What the robot can be asked to do: look with a camera, drive, stop. Nothing else.

Why: the whitelist checks the *form* of a call; a well-formed call can still ask for what no
camera can see or no wheeled base can do. A real model given "Follow the ghost in the room"
or "Bring me a beer from the fridge" picks ``find_object(description="the ghost in the
room")`` or ``find_object(description="a beer from the fridge")``, and the robot searches its
whole budget for something it can never find or never bring. So after the call passes its
schema, and before any tree is built, the person's words and the call's descriptions are
read against these rules; a refusal is a reason in words, given back in the verdict.

The robot has a camera and wheels: it can find, approach and verify what it sees, go back
to where it saw it, and stop. The rules (English words, case, plurals and punctuation
ignored):

* **Actions it cannot do** (:data:`CANNOT_DO`): "bring", "fetch", "pick up", "open the",
  "push the", ... anywhere in the request or a description refuse it, with the reason of
  that action's row, unless negated in the three words before ("find the ball but don't
  pick it up"). A verb that is also an adjective counts only with an object after it
  ("open the fridge", not "the open door").
* **What no camera sees** (:data:`UNSEEN`): a ghost, the air, a smell, a sound, a feeling
  or an idea, named anywhere. The robot judges success by looking, so a part of a
  description it cannot look at ("the radio playing music") would make the mission one it
  can never verify.
* **Out of sight** (:data:`CLOSED_PLACES`): something *in*, *inside*, *from* or *out of* a
  fridge, a drawer, a cupboard, a suitcase, ... is hidden until someone opens it, which the
  robot cannot do. Going *to* the fridge itself is fine. (Open containers, a box or a
  basket, are not listed: what lies in them may be in view.)
* **A description must name something to look for**: a kind the vocabulary knows
  (``perception.vocabulary``: the COCO classes, the kinds only a VLM finds such as "fire
  extinguisher", common things of a room, and their other names), or a colour or size with
  a noun ("the green fern", "the big red thing"). A word alone that names neither ("beer",
  "happiness", "it") is refused: the robot would not know what it was looking for.

The first three apply to the request and to every description; the last to descriptions
(a request such as "stop right there" names no object, and need not).
"""

from __future__ import annotations

import re
from typing import Sequence

from perception.vocabulary import (COLOUR_WORDS, FILLER, HEAD_ENDS, SIZE_WORDS, described_attributes,
                                   description_words)

_OBJECT = ("the", "it", "them", "this", "that", "these", "those", "a", "an", "my", "your", "some")


def _verb(*verbs: str) -> tuple[str, ...]:
    """A verb only where it takes an object ("open the fridge", not "the open door")."""
    return tuple(f"{v} {o}" for v in verbs for o in _OBJECT)


#: Actions the robot cannot do, each with the phrases that ask for it and why it cannot.
CANNOT_DO: tuple[tuple[tuple[str, ...], str], ...] = (
    (("bring", "fetch", "carry", "deliver", "get me", "get us", "go get", "hand me", "give me", "pass me",
      "serve", "take it to", "take this to", "take that to", "take them to") + _verb("get"),
     "it has no arm to bring, fetch or carry things"),
    (("pick up", "pick it up", "pick them up", "lift up", "grab", "grasp", "take hold")
     + _verb("lift", "hold", "catch", "collect"),
     "it has no gripper to pick things up or hold them"),
    (_verb("open", "close", "shut", "unlock", "lock"),
     "it cannot open or close anything"),
    (("switch on", "switch off", "turn on", "turn off", "plug in", "unplug", "knock over", "knock down", "tidy up",
      "move the", "move a", "move an", "move my", "move this", "move that", "move these", "move those")
     + _verb("push", "pull", "kick", "throw", "hit", "press", "drag", "tidy", "knock"),
     "it does not touch or operate things: it stops short of what it finds"),
    (("cook", "pour", "repair", "clean up") + _verb("clean", "wash", "wipe", "fill", "fix", "water", "feed", "empty"),
     "it does no chores: it only looks and drives"),
)

#: Things no camera can see, each with the words that name them and why. A word counts where
#: it names the thing ("the ghost in the room", "follow the sound"), not where it begins a
#: compound that is a visible object ("the air purifier", "the music box", "the sound bar").
UNSEEN: tuple[tuple[tuple[str, ...], str], ...] = (
    (("ghost", "spirit", "phantom", "spectre", "specter", "poltergeist", "soul", "invisible", "angel", "demon",
      "god", "fairy"),
     "it has no body to look at"),
    (("air", "wind", "breeze", "draught", "draft", "oxygen", "nitrogen", "fume", "vapour", "vapor"),
     "air and gases are transparent: a camera sees through them"),
    (("smell", "odour", "odor", "scent", "stink", "stench", "aroma", "fragrance", "whiff"),
     "a smell is for a nose, not a camera"),
    (("sound", "noise", "voice", "music", "song", "beep", "ringing", "echo", "whisper", "melody", "buzz",
      "buzzing", "humming"),
     "a sound is for a microphone, not a camera"),
    (("heat", "warmth", "temperature", "humidity", "radiation", "wifi", "magnetism", "electricity"),
     "the robot has no sensor for it"),
    (("idea", "thought", "love", "happiness", "joy", "sadness", "fear", "anger", "luck", "truth", "meaning",
      "freedom", "peace", "hope", "dream", "future", "silence", "nothing", "nobody", "feeling", "mood", "vibe",
      "nowhere"),
     "it is not a thing: it has no shape or colour"),
)

#: Closed places whose inside no camera sees (the robot cannot open them).
CLOSED_PLACES = ("fridge", "refrigerator", "freezer", "drawer", "cupboard", "closet", "wardrobe", "safe", "locker",
                 "cabinet", "oven", "microwave", "dishwasher", "washing machine", "envelope", "pocket", "suitcase",
                 "backpack", "handbag", "purse", "wallet")
_INTO = ("in", "inside", "from", "out of", "within", "into")

#: Words that, just before an action, mean the person does *not* ask for it.
_NEGATIONS = frozenset({"dont", "not", "never", "without", "nor", "neither"})
#: Words after an unseen word that show it names the thing itself, not a compound's first half.
_ENDS_A_NAME = HEAD_ENDS | FILLER | {"there", "here", "now", "please", "again", "then", "too", "also", "first",
                                     "quickly", "right", "away", "over", "thank", "thanks", "and", "or", "but"}
#: What a refusal tells the person the robot can do instead (the whitelist adds it to a reason).
CAN_DO = "the robot can only find, follow or go back to what its camera sees, or stop"


def _phrase(words: Sequence[str], phrase: str) -> list[int]:
    """Where the phrase's words start in ``words``."""
    wanted = description_words(phrase)
    n = len(wanted)
    return [i for i in range(len(words) - n + 1) if tuple(words[i:i + n]) == wanted]


def _negated(words: Sequence[str], at: int) -> bool:
    return any(w in _NEGATIONS for w in words[max(0, at - 3):at])


def _names_it(words: Sequence[str], at: int, n: int) -> bool:
    """Whether the unseen phrase at ``at`` names the thing: it ends the text, or a word that
    ends a name follows ("the ghost in ...", "the noise coming ..."), not a compound's noun."""
    after = words[at + n] if at + n < len(words) else ""
    return not after or after in _ENDS_A_NAME or after.endswith("ing")


def infeasible(text: str) -> str:
    """Why ``text`` (a request or a description) asks for what the robot cannot do or see, or ``""``.

    Applies the first three rules of the module docstring.
    """
    words = description_words(text)
    for phrases, why in CANNOT_DO:
        for phrase in phrases:
            if any(not _negated(words, i) for i in _phrase(words, phrase)):
                return f"{phrase!r} is not something the robot can do ({why})"
    for phrases, why in UNSEEN:
        for phrase in phrases:
            if any(_names_it(words, i, len(description_words(phrase))) for i in _phrase(words, phrase)):
                return f"{phrase!r} is nothing a camera can see ({why})"
    for place in CLOSED_PLACES:
        for i in _phrase(words, place):
            before = " ".join(w for w in words[max(0, i - 3):i] if w not in ("the", "a", "an", "my", "your"))
            if any(re.search(rf"(?:^| ){re.escape(p)}$", before) for p in _INTO):
                return f"{place!r}: what is inside a {place} is out of the camera's sight, and the robot cannot open it"
    return ""


def unseeable(description: str) -> str:
    """Why a description cannot be looked for, or ``""`` when a camera can look for it (all four rules)."""
    why = infeasible(description)
    if why:
        return why
    read = described_attributes(description)
    if read.kinds:
        return ""
    words = [w for w in read.words if w not in COLOUR_WORDS and w not in SIZE_WORDS]
    if len(words) < len(read.words) and words:
        return ""  # a colour or size, and a noun: the VLM can look for it
    if len(words) < len(read.words):
        return "it names a colour or size but no object: say what it is, e.g. 'the red ball'"
    return (f"{description.strip()[:60]!r} names nothing the robot knows how to look for: name a kind "
            "(ball, person, bottle, fire extinguisher, ...) or give its colour ('the green fern')")


__all__ = ["CANNOT_DO", "UNSEEN", "CLOSED_PLACES", "CAN_DO", "infeasible", "unseeable"]
