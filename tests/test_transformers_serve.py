"""A real OpenAI-compatible server process: `transformers serve` on 127.0.0.1 serving a
tiny random LLaVA built here, driven by `owmm replay` and `owmm record --max-steps 2`.

Every step must reach the server with its 9 images in the right layout. The check is
exact rather than by inspection: the `hf` backend feeds the same checkpoint the prompt
interleaved, and a greedy model answers the same input with the same tokens, so each
served answer must equal the local one, token count of the prompt included (the
authors' placeholder layout sends 9 literal `<IMAGE_TOKEN>` strings here instead, and
does not). The cassette recorded on the way must then replay byte-identically with the
server gone.
"""

from __future__ import annotations

import importlib.util
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest

from owmm_logs.reader import EpisodeReader
from tests.chat_server import free_port
from tests.conftest import run_owmm
from tests.replay_support import lines, make_logs

# the venv's own command first (tests run with its python, perhaps without it on PATH)
TRANSFORMERS_CLI = shutil.which("transformers", path=str(Path(sys.executable).parent)) or shutil.which("transformers")


class Served:
    def __init__(self, ckpt: Path, log: Path) -> None:
        self.log = log
        for _ in range(3):          # the free port may be taken before the server binds it: another
            if self._start(ckpt):
                return
        raise AssertionError(log.read_text(errors="replace")[-2000:])

    def _start(self, ckpt: Path) -> bool:
        """Whether the server came up (False: it lost its port to another process)."""
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}/v1"
        env = {**os.environ, "HF_HUB_OFFLINE": "1", "TRANSFORMERS_OFFLINE": "1"}
        with self.log.open("wb") as out:
            self.proc = subprocess.Popen([str(TRANSFORMERS_CLI), "serve", str(ckpt), "--host", "127.0.0.1",
                                          "--port", str(self.port), "--device", "cpu", "--format", "quiet"],
                                         stdout=out, stderr=subprocess.STDOUT, env=env, cwd=self.log.parent)
        deadline = time.monotonic() + 180
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                text = self.log.read_text(errors="replace")
                assert "address already in use" in text.lower(), text[-2000:]
                return False
            try:
                if httpx.get(f"{self.url}/models", timeout=2, trust_env=False).status_code == 200:
                    return True
            except httpx.HTTPError:
                pass
            time.sleep(0.5)         # polling for the server, not waiting a fixed time
        self.stop()
        raise AssertionError("transformers serve did not come up in 180 s")

    def chat_posts(self) -> int:
        return self.log.read_text(errors="replace").count('"POST /v1/chat/completions HTTP/1.1" 200')

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()


# Looked up, not imported: torch and transformers load only when the test runs.
MISSING = [m for m in ("torch", "transformers", "fastapi", "uvicorn") if importlib.util.find_spec(m) is None]


@pytest.mark.skipif(bool(MISSING), reason=f"not installed: {', '.join(MISSING)} (the extra `serving`)")
@pytest.mark.skipif(TRANSFORMERS_CLI is None, reason="the transformers command line is not installed")
def test_replay_and_record_against_transformers_serve(tmp_path: Path) -> None:
    from tests.hf_checkpoints import build_tiny_llava
    ckpt = tmp_path / "tiny-llava"
    build_tiny_llava(ckpt)
    logs = tmp_path / "logs"
    make_logs(logs, n=1, steps=3, size=64)
    # the local reference: the same checkpoint through the hf backend
    res = run_owmm("replay", str(logs), "--model", f"hf:{ckpt}", "--model-option", "max_new_tokens=8",
                   "--model-option", "device=cpu", "-o", str(tmp_path / "run_hf"), "--no-progress")
    assert res.returncode == 0, res.stderr
    local = lines(tmp_path / "run_hf" / "steps.jsonl")

    server = Served(ckpt, tmp_path / "serve.log")
    try:
        spec = f"openai:{server.url}"
        cas = tmp_path / "cassette"
        res = run_owmm("replay", str(logs), "--model", f"cassette:{cas}?mode=record-new&model={spec}",
                       "--model-option", "max_tokens=8", "--model-option", "retries=0",
                       "-o", str(tmp_path / "run_served"), "--no-progress")
        assert res.returncode == 0, res.stderr
        served = lines(tmp_path / "run_served" / "steps.jsonl")
        assert server.chat_posts() == 3                                  # every step reached the server
        for mine, theirs in zip(served, local, strict=True):
            a = mine["answer"]
            assert mine["status"] == "ok" and a["layout"] == "interleaved"    # chosen from the server (auto)
            assert a["served_model"] == str(ckpt) and a["finish_reason"] in ("length", "stop")
            assert a["model"] == f"openai:{ckpt}@127.0.0.1:{server.port}"
            # the same input as the local model's: the 9 images where the prompt has them
            assert (a["text"], a["prompt_tokens"]) == (theirs["answer"]["text"], theirs["answer"]["prompt_tokens"])

        rec = tmp_path / "rec"
        res = run_owmm("record", "--policy", spec, "--split", "test", "--scene-seed", "4", "--episodes", "1",
                       "--max-steps", "2", "--width", "64", "--height", "64", "--model-option", "max_tokens=8",
                       "--model-option", "retries=0", "-o", str(rec))
        assert res.returncode in (0, 1) and (rec / "episodic.json").is_file(), res.stderr
        assert server.chat_posts() == 3 + 2
        with EpisodeReader(next(rec.glob("*.mcap"))) as log:
            requests = [s.request for s in log]
        assert all(r is not None for r in requests)
        assert len(requests) == 2 and all(r is not None and r["layout"] == "interleaved" for r in requests)
        assert all(r is not None and len(r["images"]) == 9 for r in requests)
        assert json.loads((rec / "episodic.json").read_text())["policy"] == f"openai:{ckpt}@127.0.0.1:{server.port}"
    finally:
        server.stop()

    # offline: the cassette replays byte for byte what the server answered
    res = run_owmm("replay", str(logs), "--model", f"cassette:{cas}", "-o", str(tmp_path / "run_offline"),
                   "--no-progress")
    assert res.returncode == 0, res.stderr
    for name in ("steps.jsonl", "summary.json"):
        assert (tmp_path / "run_offline" / name).read_bytes() == (tmp_path / "run_served" / name).read_bytes()
