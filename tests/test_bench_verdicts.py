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


def test_a_bench_that_raises_is_a_miss_naming_its_error(tmp_path, monkeypatch) -> None:
    import sys
    import types

    from bench.run_all import run_bench
    broken = types.ModuleType("bench.bench_broken_for_test")

    def main() -> None:
        raise KeyError("foxglove_msgs/msg/ImageAnnotations")
    monkeypatch.setattr(broken, "main", main, raising=False)
    monkeypatch.setitem(sys.modules, "bench.bench_broken_for_test", broken)
    (res,) = run_bench(tmp_path / "bench_broken_for_test.py")
    assert res["ok"] is False and verdict(res) is False and "KeyError" in str(res["error"])
    monkeypatch.setattr(broken, "main", lambda: {"bench": "fine", "ratio": 1.0, "target": "≤ 2×"})
    assert run_bench(tmp_path / "bench_broken_for_test.py") == [{"bench": "fine", "ratio": 1.0, "target": "≤ 2×"}]


def test_smoke_mode_is_read_when_asked(monkeypatch) -> None:
    from bench._common import smoke, smoke_or
    monkeypatch.delenv("OWMM_BENCH_SMOKE", raising=False)
    assert not smoke() and smoke_or(1000, 3) == 1000
    monkeypatch.setenv("OWMM_BENCH_SMOKE", "1")
    assert smoke() and smoke_or(1000, 3) == 3
