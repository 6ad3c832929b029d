"""Reading every step with decoded images: EpisodeReader vs. a hand-written
mcap + mcap_ros2 + cv2.imdecode loop over the same file. Ratio = baseline time / ours
(≥ 1.0 means we are at least as fast). Target ≥ 1.0×."""

from __future__ import annotations

import sys
from pathlib import Path

import cv2
import numpy as np
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from bench._common import best_of, report, smoke_or, synthetic_log
from owmm_logs import contract
from owmm_logs.reader import EpisodeReader


def ours(path: Path) -> int:
    n = 0
    with EpisodeReader(path) as r:
        for step in r:
            assert step.rgb is not None and step.depth is not None
            n += 1
    return n


def baseline(path: Path) -> int:
    """What a user would write by hand: decode every message, decode the images."""
    n = 0
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _s, channel, _m, msg in reader.iter_decoded_messages(log_time_order=False):
            if channel.topic == contract.RGB:
                bgr = cv2.imdecode(np.frombuffer(msg.data, np.uint8), cv2.IMREAD_COLOR)
                if bgr is None:
                    raise ValueError(f"{path}: an undecodable camera frame")
                cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
            elif channel.topic == contract.DEPTH:
                np.frombuffer(msg.data, "<u2").reshape(msg.height, msg.width).astype(np.float32) * np.float32(0.001)
            elif channel.topic == contract.STEP:
                n += 1
    return n


def main() -> dict[str, object]:
    # smoke: a 10-step 64² log read once each way, only to show it runs
    steps, size, repeat = smoke_or((200, 512, 3), (10, 64, 1))
    path = synthetic_log(smoke_or("read_200", f"read_{steps}_{size}"), steps=steps, width=size, height=size)
    assert ours(path) == baseline(path) == steps
    t_ours = best_of(lambda: ours(path), repeat)
    t_base = best_of(lambda: baseline(path), repeat)
    return report(f"read all steps (decoded RGB + depth), {steps} steps {size}²", t_ours, t_base, "≥ 1.0×",
                  t_base / t_ours)


if __name__ == "__main__":
    main()
