"""Soak: random kills and random damage for a given time, counting what went wrong.

    python bench/soak.py --minutes 10 [--seed 0]

Each trial is one of:

* **kill record**: `owmm record` into a folder that already holds another run's log, killed
  (SIGKILL) at a random moment; then `owmm recover` of what it left under a .partial name;
* **kill replay**: `owmm replay -j 2` killed at a random moment, then `--resume` to the end
  (the workers must be gone, the resumed run complete);
* **damage**: a copy of a log with random damage (flipped bits, a cut, zeroed or inserted
  bytes, a chunk of garbage), given to `info`, `check`, `view --save`, `replay`, `recover`
  and `export-sft`.

It prints the number of trials and commands, the commands' outcomes by exit code, the
tracebacks seen (must be 0: every failure is one line), the input files a command
changed (must be 0), outputs left half-written under their final name (must be 0) and
replay workers that outlived their parent (must be 0). Not part of CI: it runs for as
long as it is told.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections import Counter
from collections.abc import Sequence
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))
from owmm_logs.procs import child_pids, is_alive  # noqa: E402 - after the sys.path set-up above


def owmm_command() -> list[str]:
    """The installed `owmm` console script of this Python, else the package's module."""
    script = Path(sys.executable).parent / "owmm"
    return [str(script)] if script.is_file() else [sys.executable, "-m", "owmm_cli"]


OWMM = owmm_command()
TIMEOUT_S = 120


def digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


class Tally:
    def __init__(self) -> None:
        self.trials: Counter[str] = Counter()
        self.exits: Counter[str] = Counter()
        self.tracebacks = 0
        self.inputs_changed = 0
        self.half_written = 0
        self.orphans = 0
        self.hangs = 0
        self.examples: list[str] = []

    def run(self, name: str, args: list[str], inputs: Sequence[Path] = ()) -> subprocess.CompletedProcess[str] | None:
        """Run `owmm ARGS`, counting its exit code and checking that `inputs` are unchanged."""
        before = {p: digest(p) for p in inputs if p.is_file()}
        try:
            p = subprocess.run([*OWMM, *args], capture_output=True, text=True, timeout=TIMEOUT_S, cwd=REPO)
        except subprocess.TimeoutExpired:
            self.hangs += 1
            self.exits[f"{name}:timeout"] += 1
            return None
        self.exits[f"{name}:{p.returncode}"] += 1
        if "Traceback" in p.stderr or "Traceback" in p.stdout:
            self.tracebacks += 1
            if len(self.examples) < 5:
                self.examples.append(f"{name} {' '.join(args)}\n{p.stderr[-2000:]}")
        for path, d in before.items():
            if not path.is_file() or digest(path) != d:
                self.inputs_changed += 1
                self.examples.append(f"{name} changed its input {path}")
        return p

    def print(self, elapsed_s: float) -> None:
        commands = sum(self.exits.values())
        print(f"soak: {sum(self.trials.values())} trials ({', '.join(f'{k} {v}' for k, v in sorted(self.trials.items()))}), "
              f"{commands} commands in {elapsed_s / 60:.1f} min")
        by_code: Counter[str] = Counter()
        for key, n in self.exits.items():
            by_code[key.rsplit(":", 1)[1]] += n
        print("outcomes by exit code: " + ", ".join(f"{k}: {v}" for k, v in sorted(by_code.items())))
        for key in sorted(self.exits):
            print(f"  {key:<24} {self.exits[key]}")
        print(f"tracebacks: {self.tracebacks}")
        print(f"inputs changed: {self.inputs_changed}")
        print(f"half-written outputs under a final name: {self.half_written}")
        print(f"workers outliving their parent: {self.orphans}")
        print(f"hangs (over {TIMEOUT_S} s): {self.hangs}")
        for e in self.examples:
            print("---\n" + e)


# --- damage -------------------------------------------------------------------------------
def damaged_copy(src: Path, dst: Path, rng: random.Random) -> str:
    data = bytearray(src.read_bytes())
    kind = rng.choice(["flip", "flips", "cut", "zero", "insert", "garbage"])
    if kind == "flip":
        i = rng.randrange(len(data))
        data[i] ^= 1 << rng.randrange(8)
    elif kind == "flips":
        for _ in range(rng.randint(2, 50)):
            i = rng.randrange(len(data))
            data[i] ^= 1 << rng.randrange(8)
    elif kind == "cut":
        del data[rng.randrange(len(data)):]
    elif kind == "zero":
        i = rng.randrange(len(data))
        data[i:i + rng.randint(1, 4096)] = bytes(min(len(data) - i, rng.randint(1, 4096)))
    elif kind == "insert":
        i = rng.randrange(len(data))
        data[i:i] = rng.randbytes(rng.randint(1, 64))
    else:
        i = rng.randrange(len(data))
        n = rng.randint(1, 2048)
        data[i:i + n] = rng.randbytes(n)
    dst.write_bytes(data)
    return kind


def damage_trial(t: Tally, work: Path, log: Path, rng: random.Random, n: int) -> None:
    bad = work / f"bad{n}.mcap"
    kind = damaged_copy(log, bad, rng)
    t.trials[f"damage:{kind}"] += 1
    cmd = rng.choice(["info", "check", "view", "replay", "recover", "export-sft"])
    out = work / f"out{n}"
    args = {"info": ["info", str(bad)], "check": ["check", str(bad)],
            "view": ["view", str(bad), "--save", str(out) + ".rrd"],
            "replay": ["replay", str(bad), "--model", "oracle", "-o", str(out), "--no-progress"],
            "recover": ["recover", str(bad), "-o", str(out) + ".mcap"],
            "export-sft": ["export-sft", str(bad), "-o", str(out), "--no-progress"]}[cmd]
    t.run(cmd, args, [bad, log])
    if cmd == "view" and list(work.glob(f"out{n}.rrd.*.partial")):
        t.half_written += 1
    if cmd == "export-sft" and out.exists() and not (out / "meta.json").exists():
        t.half_written += 1
    bad.unlink(missing_ok=True)


# --- kills --------------------------------------------------------------------------------
def kill_record_trial(t: Tally, work: Path, log: Path, rng: random.Random, n: int) -> None:
    t.trials["kill:record"] += 1
    out = work / f"rec{n}"
    out.mkdir()
    keep = out / "test-000001.mcap"          # another run's log: never touched
    shutil.copy(log, keep)
    before = digest(keep)
    seed = rng.choice([0, 2, 3])
    proc = subprocess.Popen([*OWMM, "record", "-o", str(out), "--scene-seed", str(seed), "--episodes", "1",
                             "--width", "64", "--height", "64", "--max-steps", "10"], cwd=REPO,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    time.sleep(rng.uniform(0.3, 4.0))
    proc.send_signal(signal.SIGKILL)
    _, err = proc.communicate()
    t.exits[f"record(killed):{proc.returncode}"] += 1
    if "Traceback" in err:
        t.tracebacks += 1
    if digest(keep) != before:
        t.inputs_changed += 1
    final = out / f"test-{seed:06d}.mcap"
    for partial in out.glob("*.partial"):
        t.run("recover(partial)", ["recover", str(partial), "-o", str(work / f"rec{n}-fixed.mcap")], [partial])
    if final.exists():      # renamed only when complete: it must pass check
        p = t.run("check(record)", ["check", str(final)])
        if p is not None and p.returncode != 0:
            t.half_written += 1
    shutil.rmtree(out, ignore_errors=True)


def kill_replay_trial(t: Tally, work: Path, logs: Path, rng: random.Random, n: int) -> None:
    t.trials["kill:replay"] += 1
    run = work / f"run{n}"
    args = [str(logs), "--model", "oracle", "-o", str(run), "-j", "2", "--no-progress"]
    inputs = sorted(logs.glob("*.mcap"))
    before = {p: digest(p) for p in inputs}
    proc = subprocess.Popen([*OWMM, "replay", *args], cwd=REPO, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    time.sleep(rng.uniform(0.4, 1.8))
    workers = child_pids(proc.pid)
    proc.send_signal(signal.SIGKILL)
    _, err = proc.communicate()
    t.exits[f"replay(killed):{proc.returncode}"] += 1
    if "Traceback" in err:
        t.tracebacks += 1
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and any(is_alive(w) for w in workers):
        time.sleep(0.05)
    t.orphans += sum(is_alive(w) for w in workers)
    if run.exists():
        t.run("replay(resume)", ["replay", *args, "--resume"], inputs)
    if any(digest(p) != d for p, d in before.items()):
        t.inputs_changed += 1
    shutil.rmtree(run, ignore_errors=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    rng = random.Random(a.seed)
    from recorders.synthetic import SyntheticSpec, write_synthetic_episode
    tally = Tally()
    with tempfile.TemporaryDirectory(prefix="owmm-soak-") as d:
        work = Path(d)
        logs = work / "logs"
        source = write_synthetic_episode(work / "source.mcap", SyntheticSpec(episode_id="soak", seed=1, steps=6,
                                                                              width=96, height=96))
        for i in range(2):      # long enough that a kill lands in the middle of a replay
            write_synthetic_episode(logs / f"ep{i}.mcap", SyntheticSpec(episode_id=f"soak-{i}", seed=2 + i,
                                                                        steps=150, width=64, height=64))
        start = time.monotonic()
        n = 0
        while time.monotonic() - start < a.minutes * 60:
            n += 1
            pick = rng.random()
            if pick < 0.15:
                kill_record_trial(tally, work, source, rng, n)
            elif pick < 0.3:
                kill_replay_trial(tally, work, logs, rng, n)
            else:
                damage_trial(tally, work, source, rng, n)
            for leftover in work.glob("out*"):
                shutil.rmtree(leftover, ignore_errors=True) if leftover.is_dir() else leftover.unlink()
        tally.print(time.monotonic() - start)
    print(json.dumps({"tracebacks": tally.tracebacks, "inputs_changed": tally.inputs_changed,
                      "half_written": tally.half_written, "orphans": tally.orphans, "hangs": tally.hangs}))


if __name__ == "__main__":
    main()
