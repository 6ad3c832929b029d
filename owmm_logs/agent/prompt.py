"""The OWMM-VLM prompt: one user message of task, scene frames, current view and history.

The template reproduces the prompt the OWMM-VLM authors trained and evaluated their
model with (their public code, MIT licence: by default the head-camera variant without the
arm-reach "green points" paragraph; ``build_prompt(..., arm_workspace=True)`` gives their
``arm_workspace_rgb`` variant, whose current view has the arm's reachable points drawn
green, with their paragraph about those points after the current view's sentence, and its
own version `ARM_WORKSPACE_PROMPT_VERSION`). A fine-tuned model is sensitive to its prompt, so
the wording, punctuation and spacing are kept as the authors wrote them, quirks
included (no space after "Robot's Task: …." before the history, the output format shown
as a Python dict). Only one thing is ours: the authors leave the history out on the
first step; we write an explicit default history instead, so that every prompt has the
same shape and a reader of the log can tell "no history" from "history lost".

The template is versioned. `PROMPT_VERSION` goes into every request record and into
the input fingerprint, so any change to the text below must bump it; otherwise replays
of old logs would silently compare answers to different questions.

Images are not inlined in the text: `Prompt.parts` interleaves text parts with
``{"type": "image", "image": i}`` items, and `Prompt.text` shows each image as
``<image>`` — which is exactly the authors' training-prompt string.
"""

from __future__ import annotations

import base64
from collections.abc import Mapping, Sequence
from typing import Any

from owmm_logs import digest
from owmm_logs.agent.types import Prompt, PromptImage

PROMPT_VERSION = "owmm-vlm/1"
#: The version of the arm-workspace variant (the same template plus `ARM_WORKSPACE_PARAGRAPH`).
ARM_WORKSPACE_PROMPT_VERSION = "owmm-vlm-arm/1"

#: The authors' paragraph of the arm-workspace variant, verbatim (spacing quirks included).
ARM_WORKSPACE_PARAGRAPH = (
    "In robot's current view, some green points may appear,indicating the positions that the "
    "robot's arm can reach. When there are green points on the object that needs to be picked, "
    "it means the robot's arm can pick up the object. When there are enough green points on the "
    "goal container where the object needs to be placed, it means the robot's arm can place the "
    "object into the goal container."
)

#: History text used when the previous step left no summarization (the first step).
DEFAULT_HISTORY = "The task has just started and the robot has not taken any action yet."

#: The placeholder LMDeploy's InternVL chat template replaces with an image (the
#: authors' served model); `to_openai_content` uses it for the paper's request layout.
LMDEPLOY_IMAGE_TOKEN = "<IMAGE_TOKEN>"

_NUMBER_WORDS = ("zero", "one", "two", "three", "four", "five", "six", "seven", "eight",
                 "nine", "ten", "eleven", "twelve")

# The output-format description, as the authors' f-string rendered their Python dict
# (single quotes, double quotes where a value holds an apostrophe).
_FORMAT_INFO = (
    "{'reasoning': \"Based on the current image information and history, think and infer "
    "the actions that need to be executed and action's information.\", "
    "'action': 'The action name of your reasoning result.', "
    "'action_information': 'If the action is \"nav_to_point\",\"pick\" or \"place\", the "
    "information format should be \"<box>[[x1, y1, x2, y2]]</box>\" to indicate location "
    "information,where x1, y1, x2, y2 are the coordinates of the bounding box;if the action "
    "is \"search_scene_frame\",the information format should be \"id\",where id is the value "
    "of the frame index you choose.', "
    "'summarization': 'summarize based on the current action information and history.'}"
)

_INTRO = (
    "You are an AI visual assistant that can manage a single robot. You receive the robot's "
    "task,one image representing the robot's current view and {count} frames of the scene "
    "from the robot's tour. You need to output the robot's next action. Actions the robot can "
    "perform are \"search_scene_frame\",\"nav_to_point\",\"pick\" and \"place\".\n"
    "These frames are from the robot's tour of the scene:\n"
)

_AFTER_FRAMES = (
    "\nIf you can not find the target you need to identify,you should find the frame that the "
    "robot should navigate to complete the task,and output \"search_scene_frame\" action and "
    "the id of frame.\nRobot's current view is: "
)

_AFTER_CURRENT = (
    ".If you can find the position that you should navigate to, pick or place,you should "
    "output your action information.\n{arm_workspace}"
    "Besides,you need to explain why you choose this action in your output and summarize by "
    "combining your chosen action with historical information.\n"
    "Robot's Task: {task}{history}Your output format should be in pure JSON format as "
    "follow:{format_info}."
)


def task_instruction(obj: str, source: str, goal: str) -> str:
    """The task sentence of the paper: ``Move {object} from the {source} to the {goal}.``"""
    return f"Move {obj} from the {source} to the {goal}."


def render_history(history: str | None) -> str:
    """The history clause as it appears in the prompt (default text when empty)."""
    text = history if history and history.strip() else DEFAULT_HISTORY
    return f"Robot's history:\"{text}\""


def _count_word(n: int) -> str:
    return _NUMBER_WORDS[n] if n < len(_NUMBER_WORDS) else str(n)


def _text(s: str) -> dict[str, Any]:
    return {"type": "text", "text": s}


def _check_images(scene_frames: Sequence[PromptImage], current: PromptImage) -> None:
    if len(scene_frames) < 1:
        raise ValueError("a prompt needs at least one scene frame")
    for pos, img in enumerate(scene_frames, start=1):
        if not isinstance(img, PromptImage):
            raise ValueError(f"scene frame {pos} is not a PromptImage")
        if img.role != "scene":
            raise ValueError(f"scene frame {pos} has role {img.role!r}, expected 'scene'")
        if img.index != pos:
            raise ValueError(f"scene frame at position {pos} is labelled Image-{img.index}; "
                             f"scene frames must be Image-1 … Image-{len(scene_frames)} in order")
    if not isinstance(current, PromptImage):
        raise ValueError("the current view is not a PromptImage")
    if current.role != "ego":
        raise ValueError(f"the current view has role {current.role!r}, expected 'ego'")
    if current.index != len(scene_frames) + 1:
        raise ValueError(f"the current view is labelled Image-{current.index}, expected "
                         f"Image-{len(scene_frames) + 1} (after the scene frames)")


def fingerprint_of(version: str, parts: Sequence[Mapping[str, Any]],
                   images: Sequence[PromptImage]) -> str:
    """The input fingerprint of a prompt's content (see `digest.input_fingerprint`)."""
    texts = [p["text"] for p in parts if p["type"] == "text"]
    return digest.input_fingerprint(version, texts, [img.sha256 for img in images])


def build_prompt(task: str, scene_frames: Sequence[PromptImage], current: PromptImage,
                 history: str, *, arm_workspace: bool = False) -> Prompt:
    """Build the OWMM-VLM prompt for one step (a pure function of its arguments).

    `scene_frames` are the pre-mapped frames labelled Image-1 … Image-N in this order
    (N = 8 in the paper), each with ``role="scene"`` and ``index`` equal to its
    position; `current` is the head-camera view, ``role="ego"``, ``index=N+1``.
    `history` is the previous step's summarization ("" on the first step).
    `arm_workspace` builds the authors' arm-workspace variant (version
    `ARM_WORKSPACE_PROMPT_VERSION`): `ARM_WORKSPACE_PARAGRAPH` follows the current view's
    sentence, on its own line; `current` should then be the view with the green points
    drawn. Off, the prompt is the default one, byte for byte.

    Raises `ValueError` for inconsistent images or an empty task: those are bugs of the
    caller, and a prompt built from them would log misleading image labels.
    """
    if not isinstance(task, str) or not task.strip():
        raise ValueError("the task instruction is empty")
    if history is None:
        history = ""
    if not isinstance(history, str):
        raise ValueError("history must be a string")
    _check_images(scene_frames, current)

    n = len(scene_frames)
    images = tuple(scene_frames) + (current,)
    parts: list[dict[str, Any]] = []
    lead = _INTRO.format(count=_count_word(n))
    for i in range(n):
        parts.append(_text(f"{lead if i == 0 else chr(10)}Image-{i + 1}:"))
        parts.append({"type": "image", "image": i})
    parts.append(_text(f"{_AFTER_FRAMES}Image-{n + 1}:"))
    parts.append({"type": "image", "image": n})
    arm = f"{ARM_WORKSPACE_PARAGRAPH}\n" if arm_workspace else ""
    parts.append(_text(_AFTER_CURRENT.format(arm_workspace=arm, task=task, history=render_history(history),
                                             format_info=_FORMAT_INFO)))
    version = ARM_WORKSPACE_PROMPT_VERSION if arm_workspace else PROMPT_VERSION
    return Prompt(version=version, task=task, history=history, parts=tuple(parts),
                  images=images, fingerprint=fingerprint_of(version, parts, images))


def is_arm_workspace_version(version: str | None) -> bool:
    """Whether a logged ``prompt_version`` is the arm-workspace variant's."""
    return version == ARM_WORKSPACE_PROMPT_VERSION


def prompt_from_record(record: Mapping[str, Any], images: Sequence[PromptImage]) -> Prompt:
    """Rebuild a logged request's prompt with the current template.

    `record` is an ``owmm.request/1`` record (its ``task`` and ``history`` are used);
    `images` are the images read back from the log — the scene frames (``role="scene"``)
    and the one current view (``role="ego"``), in any order. The record's
    ``prompt_version`` picks the variant (arm workspace or not). Compare the result with
    the record through `records.check_request_drift`.
    """
    scene = sorted((img for img in images if img.role == "scene"), key=lambda img: img.index)
    ego = [img for img in images if img.role == "ego"]
    if len(ego) != 1:
        raise ValueError(f"expected exactly one current view (role 'ego'), got {len(ego)}")
    task = record.get("task")
    if not isinstance(task, str):
        raise ValueError("the request record has no task")
    history = record.get("history") or ""
    return build_prompt(task, scene, ego[0], history,
                        arm_workspace=is_arm_workspace_version(record.get("prompt_version")))


def _mime(fmt: str) -> str:
    f = fmt.lower()
    if f in ("jpg", "jpeg"):
        return "image/jpeg"
    if f in ("png", "webp", "gif", "bmp"):
        return f"image/{f}"
    raise ValueError(f"unsupported image format {fmt!r}")


def image_data_url(img: PromptImage) -> str:
    """``data:image/<fmt>;base64,…`` of the image's exact bytes."""
    return f"data:{_mime(img.format)};base64,{base64.b64encode(img.data).decode('ascii')}"


def to_openai_content(prompt: Prompt, layout: str = "placeholder",
                      placeholder: str = LMDEPLOY_IMAGE_TOKEN) -> list[dict[str, Any]]:
    """The prompt as OpenAI chat-completions content parts (images as base64 data URLs).

    ``layout="placeholder"`` (default) is the authors' request: one text part in which
    every image stands as `placeholder`, followed by the images in prompt order. This is
    what LMDeploy's InternVL template (the paper's server) needs to put each image at its
    ``Image-N:`` label; servers that ignore interleaving would otherwise move all images
    to the front. ``layout="interleaved"`` emits text and image parts in prompt order,
    for servers that honour interleaved content.
    """
    def image_part(i: int) -> dict[str, Any]:
        return {"type": "image_url", "image_url": {"url": image_data_url(prompt.images[i])}}

    if layout == "interleaved":
        return [{"type": "text", "text": p["text"]} if p["type"] == "text" else image_part(p["image"])
                for p in prompt.parts]
    if layout != "placeholder":
        raise ValueError(f"unknown layout {layout!r} (use 'placeholder' or 'interleaved')")
    text = "".join(p["text"] if p["type"] == "text" else placeholder for p in prompt.parts)
    order = [p["image"] for p in prompt.parts if p["type"] == "image"]
    return [{"type": "text", "text": text}] + [image_part(i) for i in order]


def to_openai_messages(prompt: Prompt, layout: str = "placeholder") -> list[dict[str, Any]]:
    """The chat messages of a request: one user message, no system message."""
    return [{"role": "user", "content": to_openai_content(prompt, layout=layout)}]
