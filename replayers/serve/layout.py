"""The Foxglove layout for owmm logs, arranged like `owmm view`'s Rerun blueprint.

Top row: the head camera with the decision overlay (model and ground-truth boxes), the
agent's text (step record, answer, action, request; the replay's when served with one)
in tabs, the 3D world (the robot from /robot_description posed by /tf, the planned path,
the target, object, goal and scene-frame frusta). Bottom row: the scene frames, the
depth image, joint positions over time.

`LAYOUT_FILE` is the shipped copy (package data), which `owmm layout --foxglove` writes
without needing foxglove-sdk; `build_layout()` makes it with `foxglove.layouts` (the
`foxglove` extra), and a test checks that the two agree.
"""

from __future__ import annotations

from pathlib import Path

from owmm_logs import contract

LAYOUT_FILE = Path(__file__).with_name("foxglove_layout.json")

HEAD_CAMERA = "Head camera (what the robot saw)"


def build_layout() -> str:
    """The layout as JSON text (foxglove-sdk's `foxglove.layouts`), newline-terminated."""
    import json

    import foxglove.layouts as fl

    def raw(topic: str) -> fl.RawMessagesPanel:
        return fl.RawMessagesPanel(config=fl.RawMessagesConfig(topic_path=topic, expansion="all"))

    camera = fl.ImagePanel(title=HEAD_CAMERA, config=fl.ImageConfig(image_mode=fl.ImageModeConfig(
        image_topic=contract.RGB, calibration_topic=contract.CAMERA_INFO,
        annotations={contract.ANNOTATIONS: fl.ImageAnnotationSettings(visible=True)})))
    text = fl.TabContainer(selected_tab_index=0, tabs=[
        fl.TabItem(title="Step (what the model said)", content=raw(f"{contract.ACTION}.data")),
        fl.TabItem(title="Raw answer", content=raw(f"{contract.RESPONSE}.data")),
        fl.TabItem(title="Replay answer", content=raw(f"{contract.REPLAY_RESPONSE}.data")),
        fl.TabItem(title="Replay record", content=raw(f"{contract.REPLAY_STEP}.data")),
        fl.TabItem(title="Prompt", content=raw(f"{contract.REQUEST}.data")),
        fl.TabItem(title="Step record", content=raw(f"{contract.STEP}.data")),
    ])
    world = fl.ThreeDeePanel(title="World (what happened)", config=fl.ThreeDeeConfig(
        follow_tf=contract.MAP_FRAME, fixed_frame=contract.MAP_FRAME, follow_mode="follow-none",
        layers={"grid": fl.BaseRendererGridLayerSettings(),
                "robot": fl.BaseRendererUrdfLayerSettings(source_type="topic", topic=contract.ROBOT_DESCRIPTION)},
        topics={contract.MARKERS: fl.BaseRendererRosMarkerTopicSettings(visible=True),
                contract.PATH: fl.BaseRendererPoseTopicSettings(visible=True),
                contract.TARGET: fl.BaseRendererPoseTopicSettings(visible=True),
                contract.REPLAY_TARGET: fl.BaseRendererPoseTopicSettings(visible=True),
                contract.MAP: fl.BaseRendererRosOccupancyGridTopicSettings(visible=True)}))
    frames = fl.ImagePanel(title="Scene frames", config=fl.ImageConfig(image_mode=fl.ImageModeConfig(
        image_topic=contract.SCENE_IMAGES)))
    depth = fl.ImagePanel(title="Depth", config=fl.ImageConfig(image_mode=fl.ImageModeConfig(
        image_topic=contract.DEPTH, calibration_topic=contract.CAMERA_INFO)))
    joints = fl.PlotPanel(title="Joint positions", config=fl.PlotConfig(paths=[
        fl.PlotSeries(value=f"{contract.JOINT_STATES}.position[{i}]") for i in range(3)]))
    layout = fl.Layout(content=fl.SplitContainer(direction="column", items=[
        fl.SplitItem(proportion=3.0, content=fl.SplitContainer(direction="row", items=[
            fl.SplitItem(proportion=2.0, content=camera), fl.SplitItem(proportion=1.4, content=text),
            fl.SplitItem(proportion=2.2, content=world)])),
        fl.SplitItem(proportion=2.0, content=fl.SplitContainer(direction="row", items=[
            fl.SplitItem(proportion=2.2, content=frames), fl.SplitItem(proportion=1.0, content=depth),
            fl.SplitItem(proportion=1.6, content=joints)])),
    ]))
    return json.dumps(json.loads(layout.to_json()), indent=2, sort_keys=True, ensure_ascii=False) + "\n"


def shipped_layout() -> str:
    """The layout as shipped with the package."""
    return LAYOUT_FILE.read_text(encoding="utf-8")
