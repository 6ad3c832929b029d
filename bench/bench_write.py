"""Writing a 1,000-step log through EpisodeWriter's typed API (building and serialising
each message, buffering the step, committing and flushing it as its own chunk) vs. a raw
`mcap` Writer given the same payloads:

* baseline A — the same ROS message objects, serialised with the same CDR serialiser
  (rosbags) and added to a plain `mcap.Writer` (1 MiB chunks, no flush): the cost of
  writing these messages with no episode logic. This is the target's baseline.
* baseline B — the lower bound: the same messages already serialised to bytes.

Ratio = our throughput / the baseline's (= baseline time / our time). Target ≥ 0.8× (A).
"""

from __future__ import annotations

import io
import sys
from pathlib import Path
from typing import Any

from mcap.writer import Writer

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from bench._common import best_of, report, smoke_or, synthetic_log
from owmm_logs import contract, rosmsg
from owmm_logs.episode import EpisodeInfo
from owmm_logs.geometry import Transform, make_transform
from owmm_logs.reader import EpisodeReader
from owmm_logs.writer import EpisodeWriter


def load_payloads(path: Path) -> tuple[EpisodeInfo, list[dict[str, Any]], list[tuple[str, int, bytes]]]:
    """Decoded steps (for our writer) and the same messages serialised (for the baseline)."""
    with EpisodeReader(path) as r:
        info = r.episode
        steps: list[dict[str, Any]] = []
        for s in r:
            assert s.depth is not None, "every step of the synthetic log has depth"
            steps.append({
                "start": s.start_ns, "end": s.end_ns, "record": s.record, "rgb": s.rgb_bytes,
                "depth": (s.depth * 1000).round().astype("uint16"), "k": s.intrinsics,
                # one entry per logged /tf message, so both sides write the same messages
                "tf": [(m.log_time, [Transform(parent, child, make_transform(pose[:3], pose[3:]))
                                     for _stamp, parent, child, pose in rosmsg.tf_poses(m.data)])
                       for m in s.topic_messages(contract.TF)],
                "js": s.joint_states, "request": s.request, "response": s.response, "action": s.action,
                "path": s.path, "target": s.target, "arm": s.arm_trajectory,
            })
        raw = [(m.topic, m.log_time, bytes(m.data)) for m in r.iter_raw()]
    return info, steps, raw


def ours(info: EpisodeInfo, steps: list[dict[str, Any]]) -> int:
    buf = io.BytesIO()
    with EpisodeWriter(buf, info) as w:
        for s in steps:
            t = s["start"]
            with w.begin_step(t) as sw:
                sw.camera(t, s["rgb"], "png", s["depth"], s["k"])
                for stamp, trs in s["tf"]:
                    sw.tf(stamp, trs)
                for js in s["js"]:
                    sw.joint_state(js.stamp_ns, js.names, js.positions, js.velocities)
                sw.request(t, s["request"])
                sw.response(t, s["response"])
                sw.action(t, s["action"])
                sw.path(t, s["path"])
                if s["arm"] is not None:
                    sw.arm_trajectory(t, *s["arm"])
                if s["target"] is not None:
                    sw.target(t, s["target"])
                rec = {k: v for k, v in s["record"].items() if k not in ("schema", "index", "start_ns", "end_ns")}
                sw.end(s["end"], **rec)
        w.set_result("success")
    return buf.tell()


def prebuilt(raw: list[tuple[str, int, bytes]]) -> list[tuple[str, int, object, str]]:
    """The messages as ROS objects (what baseline A serialises)."""
    out = []
    for topic, t, data in raw:
        typename = contract.TOPICS[topic].type
        out.append((topic, t, rosmsg.deserialize(data, typename), typename))
    return out


def baseline_serialising(msgs: list[tuple[str, int, object, str]]) -> int:
    buf = io.BytesIO()
    w = Writer(buf)
    w.start(profile="ros2", library="bench")
    channels: dict[str, int] = {}
    for topic, t, msg, typename in msgs:
        cid = channels.get(topic)
        if cid is None:
            sid = w.register_schema(typename, "ros2msg", rosmsg.message_definition(typename).encode())
            cid = channels[topic] = w.register_channel(topic, "cdr", sid)
        w.add_message(cid, t, rosmsg.typestore().serialize_cdr(msg, typename), t)
    w.finish()
    return buf.tell()


def baseline(raw: list[tuple[str, int, bytes]]) -> int:
    buf = io.BytesIO()
    w = Writer(buf)
    w.start(profile="ros2", library="bench")
    channels: dict[str, int] = {}
    for topic, t, data in raw:
        cid = channels.get(topic)
        if cid is None:
            typename = contract.TOPICS[topic].type
            sid = w.register_schema(typename, "ros2msg", rosmsg.message_definition(typename).encode())
            cid = channels[topic] = w.register_channel(topic, "cdr", sid)
        w.add_message(cid, t, data, t)
    w.finish()
    return buf.tell()


def main() -> dict[str, object]:
    n, side = smoke_or((1000, 512), (10, 64))      # smoke: a 10-step 64² log, one round
    path = synthetic_log(f"steps_{n}" + smoke_or("", f"_{side}"), steps=n, width=side, height=side)
    info, steps, raw = load_payloads(path)
    raw = [m for m in raw if m[0] not in (contract.SCENE_IMAGES, contract.SCENE_POSES, contract.TF_STATIC)]
    msgs = prebuilt(raw)
    # Interleave the three, best of 7 each, so that a machine whose speed drifts during
    # the run (a shared VM) slows all of them alike.
    t_ours = t_a = t_b = float("inf")
    for _ in range(smoke_or(7, 1)):
        t_ours = min(t_ours, best_of(lambda: ours(info, steps), repeat=1))
        t_a = min(t_a, best_of(lambda: baseline_serialising(msgs), repeat=1))
        t_b = min(t_b, best_of(lambda: baseline(raw), repeat=1))
    report(f"write {n} steps vs raw mcap Writer + same CDR serialiser (A)", t_ours, t_a, "≥ 0.8×", t_a / t_ours)
    print(f"  lower bound B, raw mcap Writer with bytes already serialised: {t_b * 1e3:.1f} ms "
          f"(ratio {t_b / t_ours:.2f}×)")
    return {"bench": "write", "ours_s": t_ours, "baseline_s": t_a, "ratio": t_a / t_ours,
            "target": "≥ 0.8×", "preserialised_baseline_s": t_b, "preserialised_ratio": t_b / t_ours}


if __name__ == "__main__":
    main()
