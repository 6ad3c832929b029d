"""The identities of an owmm recording: its application id and its recording id."""

from __future__ import annotations

APPLICATION_ID = "owmm"
"""The Rerun application id of every owmm recording: one default blueprint per app."""


def recording_id_for(episode_id: str, replay_model: str | None = None) -> str:
    """The Rerun recording id of an episode's view (and of its overlay with a replay).

    Derived from the episode id alone, so the same log always lands in the same recording,
    and a replay overlay (a different recording content) in a different one.
    """
    return episode_id if replay_model is None else f"{episode_id}+replay:{replay_model}"
