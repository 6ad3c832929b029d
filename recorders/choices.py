"""The recorders' named choices, defined once and importable without the simulator, so that
the command line and a synthesis spec can check a value before anything heavy loads."""

from __future__ import annotations

SPLITS: tuple[str, ...] = ("train", "test")
"""The object and scene splits (`recorders/pybullet_fetch/scenes/catalogue.py` draws them)."""

RENDERERS: tuple[str, ...] = ("auto", "tiny", "egl")
"""The head camera's renderers (`recorders/pybullet_fetch/sensors.py`)."""


def spoken(choices: tuple[str, ...]) -> str:
    """The choices as a sentence says them: ``"auto, tiny or egl"``."""
    return choices[0] if len(choices) == 1 else f"{', '.join(choices[:-1])} or {choices[-1]}"
