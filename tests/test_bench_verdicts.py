"""bench/run_all.py's verdicts: a figure meets its target, misses it, or has none; a target
it cannot check counts as missed, so that no figure passes unchecked."""

from __future__ import annotations

import pytest

from bench.run_all import verdict


@pytest.mark.parametrize("result,want", [
    ({"ratio": 1.9, "target": "≤ 2×"}, True),
    ({"ratio": 2.1, "target": "≤ 2×"}, False),
    ({"value": 290.0, "target": "< 300 MB"}, True),
    ({"ours": 150.0, "target": "≥ 200 steps/s"}, False),
    ({"ratio": 5.0, "target": ""}, None),
    ({"ratio": 5.0, "target": "≤ 2×", "ok": True}, True),                 # the bench's own verdict wins
    ({"frame_s": 0.1, "target": "frame < 1 s, episode < 30 s"}, False),   # several conditions, no `ok`
    ({"ratio": 0.5, "target": "≥ 1.0× per message or cold"}, False),
])
def test_verdicts(result: dict[str, object], want: bool | None) -> None:
    assert verdict(result) is want
