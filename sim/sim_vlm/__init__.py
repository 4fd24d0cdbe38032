"""The simulated VLM: answers from what is in the frame it is given (SIMULATION, not a model).

Why: missions that use a VLM must be testable deterministically, including the VLM's
failure modes, and those failure modes must be the ones a real model has, or the mission
logic is tuned against an oracle. Three profiles:

* ``profile="ideal"`` (the original simulated VLM, kept so old figures can be reproduced):
  exact boxes, errors drawn independently for every request from one seeded stream (so
  asking twice looks like two independent opinions), always the prompted canonical JSON,
  latency uniform 3 s +- 1 s.
* ``profile="realistic"`` (the default of the CLI, the benchmarks and the scenario tests),
  a 7B-class open VLM at temperature 0 behind a server:

  - **Deterministic for what it sees.** The random draws behind an answer come from a hash
    of (the VLM's seed, the question, and what is seen: each visible object's identity and a
    coarse viewpoint bucket: distance bin of 25 %, azimuth of the camera around the object
    in 20 degree bins, where in the image it is (sixths of the width), its visible pixel
    count in octaves, and for verify how the crop frames it). The same object seen from
    about the same place gets the same (possibly wrong) answer, every time; a different
    viewpoint (or a differently framed crop) is a fresh draw. Re-asking on the same frame
    buys nothing, as with a real model.
  - **Errors follow what is seen.** Colours are confused with their neighbours (red<->orange,
    orange<->yellow, blue<->purple, ...) and classes with look-alikes (a far, small ball for
    a cup), more often with distance and small apparent size; small objects are missed;
    boxes are loose or offset, and sometimes cover two touching objects; a few boxes are
    hallucinated on bare floor or wall; verify says "yes" to look-alikes (yes-bias).
  - **Latency is heavy-tailed:** lognormal, median 2.5 s, P99 / median 2.5, in SIM seconds,
    from a seeded per-request stream (a server's load varies even when its answers do not).
  - **It answers in its family's native format** (``family=``, see
    ``perception.vlm.families``): canonical JSON, Qwen2.5-VL ``bbox_2d`` in pixels of the
    smart_resize'd image, Qwen2-VL ``bbox_2d`` on 0-1000 or ``<|box_start|>(x1,y1),(x2,y2)
    <|box_end|>`` tokens, Qwen3-VL ``bbox_2d`` on 0-1000 (sometimes after a ``<think>``
    block), Gemini ``box_2d`` ``[ymin, xmin, ymax, xmax]`` on 0-1000 (a list, or one object),
    PaliGemma ``<locYYYY><locXXXX><locYYYY><locXXXX> label`` on a 1024 grid (nothing at all
    when nothing is found; a bare "yes"/"no" to verify); every matching object in one answer; prose or a code fence around the JSON now and then. Verify answers
    come in the shapes real models use, at the rates of :data:`VERIFY_SHAPES`; answers to the
    open question ("what is the main object, what colour?") as JSON, a sentence, markdown
    lines, a label or a caption, at the rates of :data:`DESCRIBE_SHAPES`, truthful from what
    is seen with the same colour and class confusions, and vague ("a small object; I cannot
    tell what it is") more often as the object shrinks.
* ``profile="agreeing"``: the realistic model that **agrees with whatever it is asked
  about** (the POPE failure: section 2, InstructBLIP-13B says "yes" to an absent object in
  44.9 % of adversarial questions, LLaVA-1.5-7B in 31.1 %). Every verify question about a
  thing it knows could be in a room ("is this the red ball?" on a blue ball, or on a cup) is
  answered "yes"; locate boxes every object of the kind asked for, whatever its colour
  (section 1, GroundingME: rejection of an absent target "most models 0"). Control
  questions (a giraffe, a grand piano) and the open question, which name nothing it could
  agree with, it answers truthfully, as the realistic profile does; latency, formats and
  malformed replies are the realistic profile's. A stress test for the mission logic, not
  a model of any one VLM.

Rates (orders of magnitude, not targets; each with its published source):

* base miss ``miss_rate=0.05`` and base colour confusion ``wrong_rate=0.03`` near and large:
  section 1, Qwen2.5-VL-7B, RefCOCO val/testA Acc@0.5 90.0/92.5 (about 8-10 % wrong or no
  box), https://arxiv.org/abs/2502.13923.
* confusion growing to about 25 % far and small, look-alike distractors: section 1,
  Qwen2.5-VL-3B, Ref-Adv-s 23.8 % (https://ref-adv.github.io) and RefCOCO+ testB 74-77 %
  (attribute words, https://arxiv.org/abs/2502.13923).
* misses of small objects up to about 50 %: section 4, Grounding DINO-T COCO AP small /
  large 23.2 / 58.8, AR small 40.0 (https://github.com/IDEA-Research/GroundingDINO/issues/96);
  "small" is under 0.5 % of the image area (https://arxiv.org/abs/2502.17422).
* verify yes-bias to look-alikes 4-20 % and misses of present objects about 5-10 %: section 2,
  LLaVA-1.5-7B POPE derived "yes" to an absent object 11.5 / 18.3 / 31.1 % (random / popular /
  adversarial) and 9.3 % miss on present objects
  (https://github.com/opendatalab/HA-DPO/blob/main/ha_dpo/models/llava-v1_5/README.md),
  scaled down for a newer model on a clear crop.
* vague open answers: 2 % near, up to 32 % as the object's side shrinks to 6 px: section 4,
  BLIP-2 zero-shot VQA accuracy falls by up to 46 % as the asked-about object shrinks
  (https://arxiv.org/abs/2310.16033).
* hallucinated boxes ``hallucination_rate=0.03``: section 1, GroundingME, rejection of an
  absent target "most models 0" (https://arxiv.org/abs/2512.17495): a model asked for a thing
  that is absent tends to box something.
* latency: section 5, Qwen2.5-VL-7B BF16 vLLM 640x480 end-to-end A6000 3.2 s / A100 1.7 s
  (https://huggingface.co/RedHatAI/Qwen2.5-VL-7B-Instruct-FP8-Dynamic) -> median 2.5 s; tail
  P99 / median about 1.7 at concurrency 1 and about 4 at concurrency 8 -> 2.5.

Both profiles only know what the frame shows (the segmentation render says which object
each pixel belongs to; colours are *measured* from that object's rendered pixels) and
understand descriptions made of a colour word and a noun through small synonym tables.

The package, one concept per module (all SIMULATION): :mod:`~sim.sim_vlm.vocabulary`
(the words it understands, the colours it measures), :mod:`~sim.sim_vlm.errors` (how what
it sees turns into a wrong answer, deterministic per view), :mod:`~sim.sim_vlm.latency`
(when an answer is released, in SIM seconds), :mod:`~sim.sim_vlm.formats` (answers written
in each family's native format) and :mod:`~sim.sim_vlm.backend` (:class:`SimulatedVlm`, the
backend the client talks to). Import from ``sim.sim_vlm``.
"""

from __future__ import annotations

from sim.sim_vlm.backend import IDEAL, PROFILES, REALISTIC, SimulatedVlm
from sim.sim_vlm.errors import CLASS_LOOKALIKES, COLOUR_NEIGHBOURS, difficulty, stable_seed
from sim.sim_vlm.formats import DESCRIBE_SHAPES, NATIVE_BOX_FORMATS, VERIFY_SHAPES, grid_1000, paligemma_tokens
from sim.sim_vlm.vocabulary import COLOR_WORDS, NOUN_WORDS, color_name, describe_terms, prompt_description, surface_color

__all__ = [
    "CLASS_LOOKALIKES", "COLOR_WORDS", "COLOUR_NEIGHBOURS", "DESCRIBE_SHAPES", "IDEAL", "NATIVE_BOX_FORMATS", "NOUN_WORDS", "PROFILES",
    "REALISTIC", "VERIFY_SHAPES", "SimulatedVlm", "color_name", "describe_terms", "difficulty", "grid_1000",
    "paligemma_tokens", "prompt_description", "stable_seed", "surface_color",
]
