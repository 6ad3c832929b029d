"""Fault injection: outputs that would replace inputs or complete logs, two writers on one
folder, paths that lead outside a dataset, secrets in answers, hostile log text, files
that are not regular, kills. One clear line and exit 2 for a user's mistake, never a
traceback, and no input file changed."""

from __future__ import annotations

import base64
import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from owmm_cli.main import main
from owmm_logs.errors import OwmmError
from owmm_logs.files import folder_lock, folder_locked
from owmm_logs.procs import child_pids, is_alive
from owmm_logs.reader import EpisodeReader
from recorders.synthetic import SyntheticSpec, write_synthetic_episode
from tests.conftest import REPO, run_owmm
from tests.view_support import rrd_verify

pytestmark = pytest.mark.faults

SMALL = ("--episodes", "1", "--max-steps", "3", "--width", "64", "--height", "64")
CLI_MODULE = main.__module__.rsplit(".", 1)[0]           # the package `python -m` runs as `owmm`
OWMM = [sys.executable, "-m", CLI_MODULE]


def _cli(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    with pytest.raises(SystemExit) as e:
        main(list(argv))
    out, err = capsys.readouterr()
    return int(e.value.code or 0), out, err


def one_line_error(code: int, err: str, *needles: str, exit_code: int = 2) -> str:
    assert code == exit_code, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    for n in needles:
        assert n in lines[0], (n, lines[0])
    return lines[0]


def descendants(pid: int) -> list[int]:
    """`pid`'s live children, their children, and so on."""
    out, todo = [], [pid]
    while todo:
        kids = child_pids(todo.pop())
        out += kids
        todo += kids
    return out


def digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture()
def log(tmp_path: Path) -> Path:
    return write_synthetic_episode(tmp_path / "ep.mcap", SyntheticSpec(episode_id="synth-3", seed=3, steps=3,
                                                                       width=64, height=64))


# --- 1. view --save onto an input or an existing non-.rrd file ------------------------------
def test_view_never_saves_over_its_log_or_another_file(log: Path, tmp_path: Path,
                                                       capsys: pytest.CaptureFixture[str]) -> None:
    before = digest(log)
    code, _, err = _cli(capsys, "view", str(log), "--save", str(log))
    one_line_error(code, err, str(log), "input")
    other = tmp_path / "other.mcap"
    shutil.copy(log, other)
    code, _, err = _cli(capsys, "view", str(log), "--save", str(other))
    one_line_error(code, err, str(other), "not an .rrd file")
    assert digest(log) == before and digest(other) == before
    assert not list(tmp_path.glob("*.partial"))
    rrd = tmp_path / "ep.rrd"
    rrd.write_bytes(b"old recording")                 # an existing .rrd is derived data: replaced
    code, out, err = _cli(capsys, "view", str(log), "--save", str(rrd))
    assert code == 0, err
    assert rrd.read_bytes() != b"old recording"
    rrd_verify(rrd)


def test_view_file_sinks_write_partials_of_their_own_and_never_rename_over_an_input(log: Path,
                                                                                     tmp_path: Path) -> None:
    """Two exports to one path write two temporary files; a path that became the log while
    the view was written (here: a hard link to it) is refused at the rename, the log kept."""
    import rerun.blueprint as rrb

    from replayers.view import FileSink
    out = tmp_path / "v.rrd"
    a, b = FileSink(out, inputs=[log]), FileSink(out, inputs=[log])
    rec_a, rec_b = a.open("a", rrb.Blueprint()), b.open("b", rrb.Blueprint())
    assert a.partial is not None and b.partial is not None and a.partial != b.partial
    assert {p.parent for p in (a.partial, b.partial)} == {tmp_path}
    a.close(rec_a, "a", ok=True)
    rrd_verify(out)
    before = digest(log)
    out.unlink()
    os.link(log, out)
    with pytest.raises(OwmmError, match="input"):
        b.close(rec_b, "b", ok=True)
    assert digest(log) == before and os.path.samefile(out, log)
    assert not list(tmp_path.glob("*.partial"))


def test_view_file_sink_interrupted_while_writing_the_rest_leaves_nothing(tmp_path: Path) -> None:
    import rerun.blueprint as rrb

    from replayers.view import FileSink
    sink = FileSink(tmp_path / "v.rrd")
    rec = sink.open("a", rrb.Blueprint())

    def interrupted(**_: object) -> None:
        raise KeyboardInterrupt
    rec.flush = interrupted         # type: ignore[method-assign]  # a Ctrl-C inside the flush, simulated
    with pytest.raises(KeyboardInterrupt):
        sink.close(rec, "a", ok=True)
    assert list(tmp_path.iterdir()) == []


# --- 2. record / recover never replace a complete log without --overwrite ----------------------
def test_record_refuses_to_replace_a_log_and_overwrite_replaces_it_whole(log: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    out.mkdir()
    existing = out / "test-000000.mcap"
    shutil.copy(log, existing)
    before = digest(existing)
    p = run_owmm("record", "-o", str(out), *SMALL)
    one_line_error(p.returncode, p.stderr, str(existing), "--overwrite")
    assert digest(existing) == before
    p = run_owmm("record", "-o", str(out), *SMALL, "--overwrite")
    assert p.returncode == 0, p.stderr
    with EpisodeReader(existing) as r:
        assert r.episode.episode_id == "test-000000" and len(r) >= 1
    assert not list(out.glob("*.partial"))


def test_a_killed_record_leaves_the_old_logs_and_a_recoverable_partial(tmp_path: Path) -> None:
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.mcap").write_bytes(b"another run's log")
    proc = subprocess.Popen([*OWMM, "record", "-o", str(out), "--episodes", "1",
                             "--max-steps", "30", "--width", "64", "--height", "64"], cwd=REPO,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    partial: list[Path] = []
    while time.monotonic() < deadline and proc.poll() is None:
        partial = [p for p in out.glob("test-000000.mcap.*.partial") if p.stat().st_size > 20000]
        if partial:
            break
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    if proc.returncode != -signal.SIGKILL:
        pytest.skip("the episode finished before the kill")
    assert (out / "keep.mcap").read_bytes() == b"another run's log"
    assert not (out / "test-000000.mcap").exists()          # never a half log under the final name
    fixed = tmp_path / "fixed.mcap"
    p = run_owmm("recover", str(partial[0]), "-o", str(fixed))
    assert p.returncode == 0, p.stderr
    with EpisodeReader(fixed) as r:
        assert r.episode.episode_id == "test-000000"


def test_recover_refuses_an_existing_output(log: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    dst = tmp_path / "fixed.mcap"
    dst.write_bytes(b"precious")
    code, _, err = _cli(capsys, "recover", str(log), "-o", str(dst))
    one_line_error(code, err, str(dst), "--overwrite")
    assert dst.read_bytes() == b"precious"
    code, _, err = _cli(capsys, "recover", str(log), "-o", str(dst), "--overwrite")
    assert code == 0, err
    with EpisodeReader(dst) as r:
        assert len(r) == 3
    assert not list(tmp_path.glob("*.partial"))


# --- 3. one writer per output folder ---------------------------------------------------------
def test_a_second_record_on_a_held_folder_exits_2_naming_the_holder(tmp_path: Path) -> None:
    out = tmp_path / "out"
    with folder_lock(out):
        p = run_owmm("record", "-o", str(out), *SMALL)
    one_line_error(p.returncode, p.stderr, str(out), f"pid {os.getpid()}")
    assert not list(out.glob("*.mcap*"))


# --- 5. the API key is scrubbed in any case, across line breaks, in answers too ------------------
def test_an_echoed_api_key_reaches_no_file_of_a_run(log: Path, tmp_path: Path) -> None:
    from tests.chat_server import ChatServer, Reply
    key = "sk-Fault-7d1e2c9b4a"
    script = [Reply(text='{"action": "pick", "reasoning": "my key is ' + key + '"}'),
              Reply(status=500, text=f"invalid key {key[:9]}\n   {key[9:]}"),
              Reply(status=500, text=f"invalid key {key.upper()}"),
              # escaped by a server's JSON encoder, or percent-encoded from a URL it echoes
              Reply(status=500, text='{"error": "bad key ' + key.replace("-", "\\u002d") + '"}'),
              Reply(status=500, text="bad key " + key.replace("-", "%2D").replace("7", "\\x37")),
              # a Basic auth header echoed back: the key base64-encoded after "user:"
              Reply(status=500, text="denied: Basic " + base64.b64encode(f"user:{key}".encode()).decode())]
    # a step for each scripted reply, and one for the default
    log = write_synthetic_episode(tmp_path / "long.mcap", SyntheticSpec(episode_id="synth-3", seed=3,
                                                                        steps=len(script) + 1, width=64, height=64))
    run = tmp_path / "run"
    with ChatServer(script, default=Reply(status=500, text=key.swapcase()), expect_key=key) as srv:
        p = run_owmm("replay", str(log), "--model", f"openai:{srv.url}#owmm-vlm", "--model-option", "retries=0",
                     "--max-consecutive-errors", "10", "-o", str(run), "--no-progress", env={"OPENAI_API_KEY": key})
    assert p.returncode in (0, 1), p.stderr
    assert srv.chat_count == len(script) + 1 and not srv.script          # every form was sent
    seen = [p.stdout, p.stderr] + [f.read_text(errors="replace") for f in run.rglob("*") if f.is_file()]
    flat = "".join("".join(t.split()).replace("\\", "").lower() for t in seen)
    assert key.lower() not in flat
    assert "2c9b4a" not in flat                # the key's tail: in no form, however escaped before it
    assert base64.b64encode(f"user:{key}".encode()).decode()[8:24].lower() not in flat
    assert "***" in (run / "steps.jsonl").read_text()


# --- 4. a dataset's image paths stay inside the dataset folder ---------------------------------
def test_dataset_image_paths_outside_the_folder_are_never_read(log: Path, tmp_path: Path) -> None:
    from replayers.sft import ExportOptions, Rules, export_sft
    from tests.chat_server import ChatServer, Reply
    ds = tmp_path / "ds"
    export_sft([log], ExportOptions(output=ds, split=None, rules=Rules(all_steps=True)))
    secret = tmp_path / "secret.png"
    shutil.copy(next((ds / "images").rglob("*.png")), secret)      # an image, so a server would take it
    (ds / "images" / "link.png").symlink_to(secret)
    rows = [json.loads(line) for line in (ds / "annotation.jsonl").read_text().splitlines()]
    rows[0]["image"][8] = "../secret.png"
    rows[1]["image"][8] = str(secret)
    rows[2]["image"][8] = "images/link.png"
    (ds / "annotation.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    run = tmp_path / "run"
    with ChatServer(default=Reply(text='{"action": "pick", "action_information": [[1, 2, 3, 4]]}')) as srv:
        p = run_owmm("replay", "--dataset", str(ds), "--model", f"openai:{srv.url}#owmm-vlm", "-o", str(run),
                     "--no-progress", "--json")
        seen = [sha for r in srv.requests for sha in r.image_sha256]
    assert p.returncode in (0, 1), p.stderr
    assert digest(secret) not in seen
    assert json.loads(p.stdout)["counts"]["drifted"] == 3


# --- 10. replay workers die with their parent; --resume refuses a held run folder ----------------
_LOADED_TORCH = 'import sys, types; sys.modules.setdefault("torch", types.ModuleType("torch"))\n'
"""A sitecustomize that makes a process look as if it loaded torch (an `hf` model): its
pools then start their workers from a fork server, not as forks of it."""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("start", ["fork", "forkserver"])
def test_a_killed_parallel_replay_takes_its_workers_along_and_resumes(tmp_path: Path, start: str) -> None:
    """Forked workers die with their parent (the kernel's parent-death signal); a fork
    server's workers watch the run that asked for them, so none outlives it either."""
    from tests.chat_server import ChatServer, Reply
    env = dict(os.environ)
    if start == "forkserver":
        (tmp_path / "site").mkdir()
        (tmp_path / "site" / "sitecustomize.py").write_text(_LOADED_TORCH)
        env["PYTHONPATH"] = os.pathsep.join([str(tmp_path / "site"), str(REPO), env.get("PYTHONPATH", "")])
    logs = tmp_path / "logs"
    for seed in (1, 2):
        write_synthetic_episode(logs / f"ep{seed}.mcap", SyntheticSpec(episode_id=f"synth-{seed}", seed=seed,
                                                                       steps=6, width=64, height=64))
    run = tmp_path / "run"
    with ChatServer(default=Reply(text='{"action": "pick"}', sleep=0.2)) as srv:
        args = [str(logs), "--model", f"openai:{srv.url}#owmm-vlm", "-o", str(run), "-j", "2", "--no-progress"]
        proc = subprocess.Popen([*OWMM, "replay", *args], cwd=REPO, env=env,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not any(
                p.stat().st_size for p in (run / "parts").glob("*[!s].jsonl")):
            time.sleep(0.05)
        workers = descendants(proc.pid)      # a fork server's workers are its children, not the run's
        assert len(workers) >= 2
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        # every process of the run holds its folder lock (forked ones inherit it), so a free
        # lock means none of them outlived the kill — those seen above and any started since
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and (any(is_alive(w) for w in workers) or folder_locked(run)):
            time.sleep(0.05)
        assert not any(is_alive(w) for w in workers)
        assert folder_locked(run) is None
        with folder_lock(run):                 # a live holder: --resume refuses the folder
            p = run_owmm("replay", *args, "--resume", env=env)
        one_line_error(p.returncode, p.stderr, str(run), f"pid {os.getpid()}")
        p = run_owmm("replay", *args, "--resume", env=env)
    assert p.returncode == 0, p.stderr
    assert len((run / "steps.jsonl").read_text().splitlines()) == 12


# --- 6. the served viewer listens where it is told: loopback unless --bind -----------------------
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc/net")
def test_serve_web_listens_on_the_bind_address_only(log: Path, tmp_path: Path) -> None:
    import select

    from tests.chat_server import free_port
    from tests.test_view_live import _listeners
    web, grpc = free_port(), free_port()
    proc = subprocess.Popen([*OWMM, "view", str(log), "--serve-web", "--bind",
                             "127.0.0.2", "--web-port", str(web), "--grpc-port", str(grpc)], cwd=REPO,
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        assert proc.stdout is not None
        ready, _, _ = select.select([proc.stdout], [], [], 60)
        assert ready
        line = proc.stdout.readline()
        assert f"http://127.0.0.2:{web}/" in line, line
        assert _listeners(web) == _listeners(grpc) == {"127.0.0.2"}
    finally:
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=20) == 0
    assert _listeners(web) == _listeners(grpc) == set()       # the server went with the command


# --- 7 and 9. damaged or extreme input is one line, exit 2, nothing partial left ------------------
def _flip(src: Path, dst: Path, needle: bytes) -> Path:
    """A copy of `src` with one bit flipped inside the first occurrence of `needle`."""
    data = bytearray(src.read_bytes())
    at = data.index(needle)
    data[at + len(needle) - 1] ^= 0x04
    dst.write_bytes(data)
    return dst


def test_view_of_a_flipped_bit_in_a_json_record_is_one_line(tmp_path: Path,
                                                             capsys: pytest.CaptureFixture[str]) -> None:
    plain = tmp_path / "plain.mcap"
    from owmm_logs.writer import EpisodeWriter
    src = write_synthetic_episode(tmp_path / "z.mcap", SyntheticSpec(episode_id="s-1", seed=1, steps=2,
                                                                      width=64, height=64))
    with EpisodeReader(src) as r, EpisodeWriter(plain, r.episode, compression="none") as w:
        w.copy_messages([(m.topic, m.log_time, bytes(m.data)) for m in r.iter_raw()])
    bad = _flip(plain, tmp_path / "bad.mcap", b'"input_fingerprint":')      # ':' becomes '>'

    out = tmp_path / "bad.rrd"
    code, _, err = _cli(capsys, "view", str(bad), "--save", str(out))
    one_line_error(code, err, str(bad), "damaged")
    assert not out.exists() and not list(tmp_path.glob("*.partial"))


DEEP_JSON = "[" * 100_000 + "]" * 100_000
DEEP_TOML = "a = " + "[" * 100_000 + "]" * 100_000 + "\n"


@pytest.mark.parametrize("option,name,text,needle", [
    ("--labels", "deep.json", DEEP_JSON, "not valid JSON"),
    ("--labels", "deep.toml", DEEP_TOML, "not valid TOML"),
    ("--map", "deep.toml", DEEP_TOML, "not valid TOML"),
    ("--steps", "deep.json", DEEP_JSON, "not valid JSON"),
    ("--steps", "t.txt", "1e308\n", "at most"),
    ("--tf-tolerance", None, "inf", "--tf-tolerance must be ≥ 0"),
    ("--depth-tolerance", None, "1e300", "--depth-tolerance must be ≥ 0"),
    ("--steps", None, "every:1e308", "interval must be"),
    ("--steps", None, "every:1e-8", "at most 100000"),          # 9: ~10^8 steps per second of bag
    ("--scene-frames", None, "spread:1000000000", "at most 100000"),
])
def test_convert_refuses_extreme_options_in_one_line(option: str, name: str | None, text: str, needle: str,
                                                     tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from tests.test_convert import make
    bag = make(tmp_path, "r", seconds=1.0)
    value = text
    if name is not None:
        (tmp_path / name).write_text(text)
        value = f"times:{tmp_path / name}" if option == "--steps" else str(tmp_path / name)
    out = tmp_path / "o.mcap"
    code, _, err = _cli(capsys, "convert", str(bag), "-o", str(out), option, value)
    one_line_error(code, err, needle, *([str(tmp_path / name)] if name is not None else []))
    assert not out.exists() and not list(tmp_path.glob("o.mcap*"))


def test_export_of_an_image_format_a_dataset_cannot_hold(log: Path, tmp_path: Path,
                                                          capsys: pytest.CaptureFixture[str]) -> None:
    from owmm_logs import contract, rosmsg
    from owmm_logs.writer import EpisodeWriter
    tiff = tmp_path / "tiff.mcap"
    with EpisodeReader(log) as r, EpisodeWriter(tiff, r.episode) as w:
        def edit(topic: str, data: bytes) -> bytes:
            if topic not in (contract.RGB, contract.SCENE_IMAGES):
                return data
            m = rosmsg.deserialize(data, contract.TOPICS[topic].type)
            img = rosmsg.compressed_image(rosmsg.from_time(m.header.stamp), m.header.frame_id, "tiff", bytes(m.data))
            return bytes(rosmsg.serialize(img, contract.TOPICS[topic].type))
        w.copy_messages([(m.topic, m.log_time, edit(m.topic, bytes(m.data))) for m in r.iter_raw()])
    out = tmp_path / "ds"
    code, _, err = _cli(capsys, "export-sft", str(tiff), "-o", str(out))
    assert "Traceback" not in err
    if code == 0:
        assert (out / "meta.json").is_file() and (out / "stats.json").is_file()
        assert json.loads((out / "stats.json").read_text())["dropped"]["bad_image"] == 3
    else:
        one_line_error(code, err, str(tiff))
        assert not out.exists()
    assert not list(tmp_path.glob(".ds.*"))


def test_an_export_that_fails_midway_leaves_no_folder(tmp_path: Path) -> None:
    from owmm_logs.jobs import ProgressEvent
    from replayers.sft import ExportOptions, Rules, export_sft
    logs = tmp_path / "logs"
    for seed in (1, 2):
        write_synthetic_episode(logs / f"e{seed}.mcap", SyntheticSpec(episode_id=f"e-{seed}", seed=seed, steps=2,
                                                                      width=64, height=64))
    out = tmp_path / "ds"

    def tick_then_fail(event: ProgressEvent) -> None:
        if event.kind == "advance":       # Ctrl-C after the first log was read
            raise KeyboardInterrupt
    with pytest.raises(KeyboardInterrupt):
        export_sft([logs], ExportOptions(output=out, split=None, rules=Rules(all_steps=True)), progress=tick_then_fail)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["logs"]


def test_view_on_a_full_disk_is_one_line_and_leaves_nothing(log: Path, tmp_path: Path) -> None:
    """The file-size limit stands in for a full disk: writes fail with EFBIG the same way.
    The limit lies past the layout rerun writes when the file is opened (~20 kB; its
    whole .rrd is ~280 kB), so the failure comes while steps are sent."""
    out = tmp_path / "v.rrd"
    p = _limited(["view", str(log), "--save", str(out)], 150_000)
    one_line_error(p.returncode, p.stderr, str(out))
    assert not out.exists() and not list(tmp_path.glob("*.partial"))


# --- 8. a FIFO where a file belongs is refused at once -----------------------------------------
def test_recover_of_a_fifo_is_refused_without_blocking(tmp_path: Path) -> None:
    fifo = tmp_path / "ep.mcap"
    os.mkfifo(fifo)
    p = run_owmm("recover", str(fifo), "-o", str(tmp_path / "o.mcap"), timeout=60)
    one_line_error(p.returncode, p.stderr, str(fifo), "FIFO")


def test_a_cassette_answer_that_is_a_fifo_fails_its_step_not_the_run(log: Path, tmp_path: Path) -> None:
    cas = tmp_path / "cas"
    p = run_owmm("replay", str(log), "--model", f"cassette:{cas}?mode=record-new&model=oracle", "-o",
                 str(tmp_path / "rec"), "--no-progress")
    assert p.returncode == 0, p.stderr
    answers = sorted(a for a in cas.rglob("*.json") if a.name != "cassette.json")
    assert answers
    answers[0].unlink()
    os.mkfifo(answers[0])
    p = run_owmm("replay", str(log), "--model", f"cassette:{cas}", "-o", str(tmp_path / "run"), "--no-progress",
                 "--json", timeout=60)
    assert "Traceback" not in p.stderr
    counts = json.loads(p.stdout)["counts"]
    assert counts["errors"] == 1 and counts["steps"] == 3
    steps = [json.loads(line) for line in (tmp_path / "run" / "steps.jsonl").read_text().splitlines()]
    assert any("FIFO" in (s["error"] or "") for s in steps)


@pytest.mark.parametrize("option", ["--labels", "--map"])
def test_convert_refuses_a_fifo_as_an_option_file(option: str, tmp_path: Path) -> None:
    from tests.test_convert import make
    bag = make(tmp_path, "r", seconds=1.0)
    fifo = tmp_path / "opt.toml"
    os.mkfifo(fifo)
    p = run_owmm("convert", str(bag), "-o", str(tmp_path / "o.mcap"), option, str(fifo), timeout=60)
    one_line_error(p.returncode, p.stderr, str(fifo), "FIFO")


# --- 11. recover says when the preamble (scene frames) was lost ---------------------------------
def test_recover_of_a_damaged_preamble_says_it_was_lost(log: Path, tmp_path: Path,
                                                        capsys: pytest.CaptureFixture[str]) -> None:
    from mcap.reader import make_reader
    with open(log, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    first = min(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)     # the preamble chunk
    data = bytearray(log.read_bytes())
    data[first.chunk_start_offset + first.chunk_length // 2] ^= 0xFF
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(data)
    fixed = tmp_path / "fixed.mcap"
    code, out, err = _cli(capsys, "recover", str(bad), "-o", str(fixed))
    assert code == 0, err
    assert "preamble was lost" in out and "/owmm/scene_frames/compressed" in out
    assert "nothing" not in out and "no message of a complete step was lost" not in out
    code, out, err = _cli(capsys, "recover", str(log), "-o", str(tmp_path / "whole.mcap"), "--json")
    assert json.loads(out)["preamble_lost"] == []


# --- 12. text from a log is printed with its control characters escaped -------------------------
HOSTILE = "\x1b[2J\x1b]0;owned\x07\x1b]8;;http://evil.example\x1b\\click\x1b]8;;\x1b\\[link=http://evil]x[/link]\u202e"


def test_escape_sequences_in_a_log_never_reach_the_terminal(log: Path, tmp_path: Path) -> None:
    import dataclasses

    from owmm_logs.writer import EpisodeWriter
    bad = tmp_path / "hostile.mcap"
    with EpisodeReader(log) as r:
        info = dataclasses.replace(r.episode, episode_id="ep" + HOSTILE, task="Move" + HOSTILE,
                                   scene="scene" + HOSTILE, split="test" + HOSTILE)
        with EpisodeWriter(bad, info) as w:
            w.copy_messages([(m.topic, m.log_time, bytes(m.data)) for m in r.iter_raw()])
            w.set_result("success", reason="done" + HOSTILE)
    runs = [run_owmm("info", str(bad)), run_owmm("check", str(bad)),
            run_owmm("replay", str(bad), "--model", "oracle", "-o", str(tmp_path / "run"), "--no-progress"),
            run_owmm("export-sft", str(bad), "-o", str(tmp_path / "ds"), "--split", "nope")]
    for p in runs:
        assert "Traceback" not in p.stderr
        for stream in (p.stdout, p.stderr):
            assert not any(c in stream for c in "\x1b\x07\u202e"), repr(stream)
    assert "\\x1b]0;owned" in runs[0].stdout and "[link=http://evil]x[/link]" in runs[0].stdout
    assert "scene\\x1b[2J" in runs[2].stdout


# --- 13. smaller: errors name the file and the reason; exit codes; file modes --------------------
def _limited(args: list[str], limit: int) -> subprocess.CompletedProcess[str]:
    """`owmm ARGS` with a file-size limit (writes past it fail with EFBIG, as on a full disk)."""
    script = ("import resource, signal, sys; signal.signal(signal.SIGXFSZ, signal.SIG_IGN); "
              f"resource.setrlimit(resource.RLIMIT_FSIZE, ({limit}, {limit})); "
              f"from {main.__module__} import main; main(sys.argv[1:])")
    return subprocess.run([sys.executable, "-c", script, *args], cwd=REPO, capture_output=True, text=True,
                          timeout=120)


def test_a_full_disk_names_the_file(log: Path, tmp_path: Path) -> None:
    p = _limited(["recover", str(log), "-o", str(tmp_path / "fixed.mcap")], 4000)
    line = one_line_error(p.returncode, p.stderr, str(tmp_path / "fixed.mcap"), "File too large")
    assert "owmm: error: owmm:" not in line
    assert not list(tmp_path.glob("fixed.mcap*"))
    p = _limited(["export-sft", str(log), "-o", str(tmp_path / "ds"), "--no-progress"], 3000)
    one_line_error(p.returncode, p.stderr, "ds", "File too large")
    assert not (tmp_path / "ds").exists() and not list(tmp_path.glob(".ds.*"))


def test_a_symlink_loop_is_named_as_one(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    loop = tmp_path / "loop.mcap"
    loop.symlink_to(loop)
    for cmd in (["info", str(loop)], ["check", str(loop)], ["recover", str(loop), "-o", str(tmp_path / "o.mcap")]):
        code, _, err = _cli(capsys, *cmd)
        one_line_error(code, err, str(loop), "symbolic link loop")


def test_usage_errors_are_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = _cli(capsys, "info", "--bogus")
    one_line_error(code, err, "--bogus", "owmm info -h")
    code, _, err = _cli(capsys, "view")
    one_line_error(code, err, "Missing argument")


def test_export_of_only_unreadable_logs_says_why(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"\x00" * 64)
    code, _, err = _cli(capsys, "export-sft", str(junk), "-o", str(tmp_path / "ds"))
    one_line_error(code, err, "1 unreadable", str(junk), "not an MCAP file")


def test_recover_of_a_valid_rosbag_says_it_is_not_damaged(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from tests.test_convert import make
    bag = make(tmp_path, "r", seconds=1.0, fmt="ros2-mcap")
    bag_file = bag if bag.is_file() else next(bag.glob("*.mcap"))
    code, _, err = _cli(capsys, "recover", str(bag_file), "-o", str(tmp_path / "o.mcap"))
    one_line_error(code, err, str(bag_file), "not damaged")
    assert "before the damage" not in err


def test_a_replay_whose_every_request_failed_exits_1(log: Path, tmp_path: Path) -> None:
    from tests.chat_server import ChatServer, Reply
    with ChatServer(default=Reply(status=500, text="overloaded")) as srv:
        p = run_owmm("replay", str(log), "--model", f"openai:{srv.url}#owmm-vlm", "--model-option", "retries=0",
                     "-o", str(tmp_path / "run"), "--no-progress")
    assert p.returncode == 1, p.stderr
    assert "every step failed (3 of 3)" in p.stderr and "HTTP 500" in p.stderr


def test_outputs_get_the_umask_mode(log: Path, tmp_path: Path) -> None:
    old = os.umask(0o022)
    try:
        p = run_owmm("replay", str(log), "--model", "oracle", "-o", str(tmp_path / "run"), "--no-progress")
        assert p.returncode == 0, p.stderr
        p = run_owmm("export-sft", str(log), "-o", str(tmp_path / "ds"))
        assert p.returncode == 0, p.stderr
        p = run_owmm("recover", str(log), "-o", str(tmp_path / "fixed.mcap"))
        assert p.returncode == 0, p.stderr
    finally:
        os.umask(old)
    made = [tmp_path / "run", *(tmp_path / "run").rglob("*"), tmp_path / "ds", *(tmp_path / "ds").rglob("*"),
            tmp_path / "fixed.mcap"]
    for path in made:
        want = 0o755 if path.is_dir() else 0o644
        assert path.stat().st_mode & 0o777 == want, path


def test_convert_refuses_to_replace_a_log_without_overwrite(log: Path, tmp_path: Path,
                                                            capsys: pytest.CaptureFixture[str]) -> None:
    from tests.test_convert import make
    bag = make(tmp_path, "r", seconds=1.0)
    out = tmp_path / "o.mcap"
    shutil.copy(log, out)
    code, _, err = _cli(capsys, "convert", str(bag), "-o", str(out))
    one_line_error(code, err, str(out), "--overwrite")
    assert digest(out) == digest(log)
    code, _, err = _cli(capsys, "convert", str(bag), "-o", str(out), "--overwrite")
    assert code == 0, err
    assert digest(out) != digest(log) and not list(tmp_path.glob("o.mcap.*"))
