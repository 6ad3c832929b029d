"""Bad input: one clear line on stderr and exit 2, never a traceback."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TypeVar

import pytest
from mcap.reader import make_reader
from mcap.writer import Writer

from owmm_cli.main import main
from tests.conftest import run_owmm

_T = TypeVar("_T")


def _present(value: _T | None) -> _T:
    """`value`, which the log must hold (a failed assertion when it does not)."""
    assert value is not None
    return value


def _cli(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    with pytest.raises(SystemExit) as e:
        main(list(argv))
    out, err = capsys.readouterr()
    return int(e.value.code or 0), out, err


def _assert_one_line_error(code: int, err: str, *needles: str) -> None:
    assert code == 2, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    for n in needles:
        assert n in lines[0], (n, lines[0])


def _not_ros2(tmp_path: Path) -> Path:
    p = tmp_path / "plain.mcap"
    with open(p, "wb") as f:
        w = Writer(f)
        w.start(profile="", library="test")
        sid = w.register_schema("Foo", "jsonschema", b"{}")
        cid = w.register_channel("/foo", "json", sid)
        w.add_message(cid, 1, b"{}", 1)
        w.finish()
    return p


def _ros2_not_owmm(tmp_path: Path) -> Path:
    p = tmp_path / "other.mcap"
    with open(p, "wb") as f:
        w = Writer(f)
        w.start(profile="ros2", library="test")
        w.finish()
    return p


@pytest.mark.parametrize("command", ["info", "check"])
def test_bad_paths(command: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(bytes(range(256)) * 64)
    cases = {
        str(tmp_path / "missing.mcap"): "no such file",
        str(tmp_path): "is a directory",
        str(empty): "empty file",
        str(junk): "not an MCAP file",
        str(_not_ros2(tmp_path)): "profile is '', not 'ros2'",
        str(_ros2_not_owmm(tmp_path)): "not an owmm episode log",
    }
    for path, needle in cases.items():
        code, _out, err = _cli(capsys, command, path)
        _assert_one_line_error(code, err, path, needle)


def test_bad_input_through_the_console_script(tmp_path: Path) -> None:
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"\x00" * 100)
    for args in (["info", str(junk)], ["check", str(tmp_path / "nope.mcap")],
                 ["recover", str(junk), "-o", str(tmp_path / "o.mcap")]):
        p = run_owmm(*args)
        _assert_one_line_error(p.returncode, p.stderr, str(args[1]))


def test_check_reports_truncation_and_recover_salvages_every_complete_step(
        synthetic_log: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    data = synthetic_log.read_bytes()
    with open(synthetic_log, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    chunks = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    code, out, _ = _cli(capsys, "info", str(synthetic_log), "--json")
    steps = json.loads(out)["steps"]
    # Steps are committed as their own chunks after the preamble chunk: step k is whole
    # on disk once chunk k+1 is; the last chunk holds /owmm/result.
    chunk_ends = [c.chunk_start_offset + c.chunk_length for c in chunks]
    assert len(chunk_ends) == steps + 2

    import random
    rng = random.Random(1234)
    offsets = sorted({0, 1, 7, 8, 9, 40, chunk_ends[0], chunk_ends[3], chunk_ends[3] - 1, len(data) - 1,
                      len(data) - 8} | {rng.randrange(0, len(data)) for _ in range(24)})
    assert len(offsets) >= 20
    for off in offsets:
        cut = tmp_path / f"cut_{off}.mcap"
        cut.write_bytes(data[:off])
        code, _o, err = _cli(capsys, "check", str(cut))
        if off == 0:
            _assert_one_line_error(code, err, "empty file")
            continue
        _assert_one_line_error(code, err, str(cut), "truncated")
        fixed = tmp_path / f"fixed_{off}.mcap"
        code, out, err = _cli(capsys, "recover", str(cut), "-o", str(fixed), "--json")
        if off < 9:   # not even a header: nothing to salvage, and it says so
            _assert_one_line_error(code, err, str(cut))
            continue
        if code == 2:  # cut before the episode metadata: nothing identifies the episode
            assert off < chunk_ends[0] and "owmm.episode" in err, (off, err)
            continue
        assert code == 0, err
        report = json.loads(out)
        expected = sum(1 for end in chunk_ends[1:-1] if end <= off)
        assert report["steps_kept"] == expected, (off, report)
        assert report["readable_bytes"] <= off
        code, out, err = _cli(capsys, "check", str(fixed))
        if expected == 0:   # a valid file, but an episode needs at least one step
            assert code == 1 and "the log has no steps" in out, (off, out, err)
        else:
            assert code == 0, (off, out, err)
        code, out, _ = _cli(capsys, "info", str(fixed), "--json")
        info = json.loads(out)
        assert info["steps"] == expected
        # The result survives once its chunk (/owmm/result) is on disk, before its metadata record.
        assert info["result"]["outcome"] == ("success" if off >= chunk_ends[-1] else "truncated")


def test_recover_of_a_complete_file_loses_nothing(synthetic_log: Path, tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    out_path = tmp_path / "same.mcap"
    code, out, err = _cli(capsys, "recover", str(synthetic_log), "-o", str(out_path), "--json")
    assert code == 0, err
    rep = json.loads(out)
    assert rep["steps_kept"] == 8 and rep["lost_messages"] == {} and rep["lost_bytes"] == 0
    from owmm_logs.reader import EpisodeReader
    with EpisodeReader(synthetic_log) as a, EpisodeReader(out_path) as b:
        assert [(m.topic, m.log_time, m.data) for m in a.iter_raw()] == \
               [(m.topic, m.log_time, m.data) for m in b.iter_raw()]
        assert a.result == b.result


def test_recover_refuses_to_overwrite_its_input(synthetic_log: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, _o, err = _cli(capsys, "recover", str(synthetic_log), "-o", str(synthetic_log))
    _assert_one_line_error(code, err, "output path other than the input")




def _flip_inside_chunk(src: Path, dst: Path, k: int) -> None:
    data = bytearray(src.read_bytes())
    with open(src, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    chunks = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    c = chunks[k]
    data[c.chunk_start_offset + c.chunk_length // 2] ^= 0xFF
    dst.write_bytes(bytes(data))


def test_a_damaged_chunk_is_one_line_everywhere_and_recover_skips_only_it(
        synthetic_log: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "flipped.mcap"
    _flip_inside_chunk(synthetic_log, bad, 3)          # step 2's chunk
    for args in (["check", str(bad)], ["info", str(bad)]):
        p = run_owmm(*args)
        if p.returncode == 0:                          # info needs only the summary: fine
            assert args[0] == "info"
            continue
        _assert_one_line_error(p.returncode, p.stderr, str(bad), "damaged chunk")
    fixed = tmp_path / "fixed.mcap"
    code, out, err = _cli(capsys, "recover", str(bad), "-o", str(fixed), "--json")
    assert code == 0, err
    rep = json.loads(out)
    assert rep["damaged_chunks"] == 1 and rep["steps_kept"] == 7 and rep["steps_lost"] == 1
    from owmm_logs.reader import EpisodeReader
    with EpisodeReader(fixed) as r:
        assert [s.index for s in r] == [0, 1, 3, 4, 5, 6, 7]
        assert _present(r.result)["extra"]["missing_steps"] == [2]
    code, out, _ = _cli(capsys, "check", str(fixed))
    assert code == 0, out


def test_crc_mismatch_in_an_uncompressed_chunk_is_found(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from owmm_logs.episode import EpisodeInfo
    from owmm_logs.writer import EpisodeWriter
    path = tmp_path / "plain.mcap"
    with EpisodeWriter(path, EpisodeInfo(episode_id="e", task="t", scene="s"), compression="none") as w:
        with w.begin_step(10) as s:
            s.response(10, "the answer is pick the apple")
    data = path.read_bytes().replace(b"pick the apple", b"pick the pearl")
    path.write_bytes(data)
    code, _o, err = _cli(capsys, "check", str(path))
    _assert_one_line_error(code, err, "damaged chunk")
