"""The simulator's speed: one 512×512 head-camera frame (TinyRenderer on the CPU; target
< 1 s a frame) and a scripted oracle episode at 512×512 — pre-mapping, then navigate, pick,
navigate, place with a render per step, as `tests/test_sim_planners.py` runs it (target
< 30 s). Wall times, best of a few runs."""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from bench._common import best_of  # noqa: E402
from recorders.pybullet_fetch.sim import Sim  # noqa: E402

FRAME_TARGET_S = 1.0
EPISODE_TARGET_S = 30.0


def scripted_episode(split: str = "train", seed: int = 3) -> float:
    """Pre-map, then carry the object to the goal; the object's final distance to it."""
    with Sim(split, seed) as sim:
        sim.premap()
        sim.render()
        for target, act in ((sim.object_position(), "pick"), (sim.goal_position(), "place")):
            plan = sim.plan_base_to(target)
            for _ in sim.follow(plan):
                pass
            sim.look_at(target)
            sim.render()
            res = sim.pick(target) if act == "pick" else sim.place(target)
            if not res.ok:
                raise RuntimeError(f"{act}: {res.reason}")
            sim.render()
        return sim.object_to_goal_distance()


def main() -> dict[str, object]:
    with Sim("train", 3) as sim:
        sim.render()                      # the first frame pays for the scene's textures
        frame = best_of(sim.render, repeat=5)
    print(f"one 512×512 frame: {frame * 1e3:.0f} ms ({sim.renderer}; target < {FRAME_TARGET_S * 1e3:.0f} ms)")
    t = time.perf_counter()
    scripted_episode()
    episode = time.perf_counter() - t
    print(f"scripted oracle episode at 512×512: {episode:.2f} s (target < {EPISODE_TARGET_S:.0f} s)")
    return {"bench": "sim", "frame_s": frame, "episode_s": episode,
            "target": f"frame < {FRAME_TARGET_S} s, episode < {EPISODE_TARGET_S} s",
            "ok": frame < FRAME_TARGET_S and episode < EPISODE_TARGET_S}


if __name__ == "__main__":
    main()
