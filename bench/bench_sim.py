"""The simulator's speed: TinyRenderer against EGL per frame at 160², 320² and 512² (wall
and CPU; `renderer="auto"` also weighs the validity protocol, see
recorders/pybullet_fetch/sensors.py); one 512×512 head-camera frame (target
< 1 s a frame) and a scripted oracle episode at 512×512 — pre-mapping, then navigate, pick,
navigate, place with a render per step, as `tests/test_sim_planners.py` runs it (target
< 30 s). Wall times, best of a few runs."""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from bench._common import best_of, smoke_or
from recorders.pybullet_fetch.sim import Sim

FRAME_TARGET_S = 1.0
EPISODE_TARGET_S = 30.0


def scripted_episode(split: str = "train", seed: int = 3, size: int = 512) -> float:
    """Pre-map, then carry the object to the goal; the object's final distance to it."""
    with Sim(split, seed, size, size) as sim:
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


def renderer_costs(size: int, renderer: str, repeat: int = 7) -> tuple[float, float, str]:
    """(median wall s, median CPU s of this process and its threads, renderer used) of one
    size×size frame with segmentation, as the agent loop renders it."""
    with Sim("train", 3, size, size, renderer=renderer) as sim:
        sim.render_image()                # the first frame pays for the scene's textures
        wall, cpu = [], []
        for _ in range(repeat):
            t, c = time.perf_counter(), time.process_time()
            sim.render_image()
            wall.append(time.perf_counter() - t)
            cpu.append(time.process_time() - c)
        return sorted(wall)[repeat // 2], sorted(cpu)[repeat // 2], sim.renderer


def compare_renderers() -> list[dict[str, object]]:
    """TinyRenderer against EGL at the test size and the paper's, in CPU time (a synthesis
    run keeps every core busy with episodes). `renderer="auto"` weighs this against the
    validity protocol (see recorders/pybullet_fetch/sensors.py)."""
    rows = []
    repeat = smoke_or(7, 1)                 # smoke: one tiny size, one frame each
    for size in smoke_or((160, 320, 512), (64,)):
        tw, tc, _ = renderer_costs(size, "tiny", repeat)
        ew, ec, used = renderer_costs(size, "egl", repeat)
        if used != "egl":
            print(f"{size}²: the EGL plugin does not load here; TinyRenderer {tw * 1e3:.0f} ms")
            continue
        with Sim("train", 3, size, size) as sim:
            auto = sim.renderer
        print(f"{size}² frame: TinyRenderer {tw * 1e3:.0f} ms wall / {tc * 1e3:.0f} ms CPU · EGL {ew * 1e3:.0f} ms "
              f"wall / {ec * 1e3:.0f} ms CPU · CPU ratio tiny/egl {tc / ec:.2f}× · auto takes {auto}")
        rows.append({"bench": f"render {size}", "tiny_cpu_s": tc, "egl_cpu_s": ec, "tiny_wall_s": tw,
                     "egl_wall_s": ew, "auto": auto})
    return rows


def main() -> dict[str, object]:
    compare_renderers()
    size = smoke_or(512, 64)                # smoke: a 64² camera, one timed frame
    with Sim("train", 3, size, size) as sim:
        sim.render()                      # the first frame pays for the scene's textures
        frame = best_of(sim.render, repeat=smoke_or(5, 1))
    print(f"one {size}×{size} frame: {frame * 1e3:.0f} ms ({sim.renderer}; target < {FRAME_TARGET_S * 1e3:.0f} ms)")
    t = time.perf_counter()
    scripted_episode(size=size)
    episode = time.perf_counter() - t
    print(f"scripted oracle episode at {size}×{size}: {episode:.2f} s (target < {EPISODE_TARGET_S:.0f} s)")
    return {"bench": "sim", "frame_s": frame, "episode_s": episode,
            "target": f"frame < {FRAME_TARGET_S} s, episode < {EPISODE_TARGET_S} s",
            "ok": frame < FRAME_TARGET_S and episode < EPISODE_TARGET_S}


if __name__ == "__main__":
    main()
