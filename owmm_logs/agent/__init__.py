"""The agent contract: prompt, action parsing, back-projection, log records.

Pure functions only (no I/O): the simulator, the rosbag converter, the replayer and the
dataset export all build and read agent steps through this package, so they agree on
what the model saw and what its answer meant.
"""

from owmm_logs.agent.backproject import (
    Target,
    back_project,
    box_from_pixels,
    norm_to_pixel,
    pixel_to_norm,
    project,
    unproject,
)
from owmm_logs.agent.parse import (
    BOX_FORMATS,
    MAX_ANSWER_CHARS,
    Action,
    format_answer,
    parse_action,
)
from owmm_logs.agent.prompt import (
    ARM_WORKSPACE_PARAGRAPH,
    ARM_WORKSPACE_PROMPT_VERSION,
    DEFAULT_HISTORY,
    LMDEPLOY_IMAGE_TOKEN,
    PROMPT_VERSION,
    build_prompt,
    fingerprint_of,
    image_data_url,
    is_arm_workspace_version,
    prompt_from_record,
    render_history,
    task_instruction,
    to_openai_content,
    to_openai_messages,
)
from owmm_logs.agent.records import (
    action_from_record,
    action_record,
    check_request_drift,
    image_ref,
    request_record,
)
from owmm_logs.agent.types import GroundTruth, Prompt, PromptImage

__all__ = [
    "ARM_WORKSPACE_PARAGRAPH", "ARM_WORKSPACE_PROMPT_VERSION", "Action", "BOX_FORMATS",
    "DEFAULT_HISTORY", "GroundTruth", "LMDEPLOY_IMAGE_TOKEN", "MAX_ANSWER_CHARS",
    "PROMPT_VERSION", "Prompt", "PromptImage", "Target", "action_from_record", "action_record",
    "back_project", "box_from_pixels", "build_prompt", "check_request_drift", "fingerprint_of",
    "format_answer", "image_data_url", "image_ref", "is_arm_workspace_version", "norm_to_pixel",
    "parse_action",
    "pixel_to_norm", "project", "prompt_from_record", "render_history", "request_record",
    "task_instruction", "to_openai_content", "to_openai_messages", "unproject",
]
