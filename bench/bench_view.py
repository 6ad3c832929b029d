"""Rerun export: `owmm view --save` vs. `rerun mcap convert` on the same file, and the
sample's wall time.

Targets: on a ≥ 150 MB log, ours ≤ 2.5× the converter's wall time (the view turns every
step into camera, scene-frame, 3D, robot, text and plot entities where the converter maps
ROS messages one to one); on the committed sample (`sample_logs/demo_episode.mcap`, a recorded episode),
≤ 1.5 s wall in all. On small logs process start-up dominates (importing rerun-sdk alone
is ~0.5 s), so their ratio is printed without a target.

The logs: the sample, and seeded synthetic episodes at 512²: 200 steps of flat-shaded
frames (small PNGs), 200 steps of incompressible frames (157 MiB: bytes dominate) and,
with ``--big``, 1,300 steps of them (1 GB). Each is timed as the command a user types (a
fresh process each, Python start-up included); the two commands alternate, round after
round, so that the machine's drift reaches both alike, and the best round of each counts.
Our packages' bytecode is compiled first, as an install leaves it (`compile_packages`).
The 157 MiB log is also timed as a library call in a warm process (start-up excluded),
and, for information, what rerun-sdk alone costs there: a fresh interpreter importing it,
and writing the view's chunks (made beforehand) to an .rrd.
"""

from __future__ import annotations

import argparse
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from bench._common import compile_packages, report, smoke_or, synthetic_log

if TYPE_CHECKING:   # the viewer (rerun) is imported inside the functions that measure it
    from replayers.view.columns import Chunk

BIN = Path(sys.executable).parent
SAMPLE = Path(__file__).resolve().parent.parent / "sample_logs" / "demo_episode.mcap"
LARGE_BYTES = 150_000_000
"""Logs from this size on are held to `RATIO_TARGET` (below it, start-up dominates)."""
RATIO_TARGET = "≤ 2.5×"
SAMPLE_TARGET_S = 1.5


def wall_and_cpu(fn: Callable[[], object]) -> tuple[float, float]:
    """Wall time and CPU time (user + system, this process and its children) of one run."""
    r0, c0, t0 = resource.getrusage(resource.RUSAGE_CHILDREN), resource.getrusage(resource.RUSAGE_SELF), \
        time.perf_counter()
    fn()
    t1, r1, c1 = time.perf_counter(), resource.getrusage(resource.RUSAGE_CHILDREN), \
        resource.getrusage(resource.RUSAGE_SELF)
    used = sum(getattr(b, f) - getattr(a, f) for a, b in ((r0, r1), (c0, c1)) for f in ("ru_utime", "ru_stime"))
    return t1 - t0, used


def alternate(fns: dict[str, Callable[[], object]], rounds: int,
              walls: dict[str, list[float]] | None = None) -> dict[str, tuple[float, float]]:
    """Best wall and best CPU time of each function, running them in turn for `rounds` rounds
    (each round in another order, so that none always runs first, after the other's writes);
    each round's wall times are appended to `walls` when given."""
    best = {k: (float("inf"), float("inf")) for k in fns}
    names = list(fns)
    for r in range(rounds):
        for k in names[r % len(names):] + names[:r % len(names)]:
            w, c = wall_and_cpu(fns[k])
            best[k] = (min(best[k][0], w), min(best[k][1], c))
            if walls is not None:
                walls.setdefault(k, []).append(w)
    return best


def ours(log: Path, out: Path) -> None:
    subprocess.run([str(BIN / "owmm"), "view", str(log), "--save", str(out)], check=True, capture_output=True)


def baseline(log: Path, out: Path) -> None:
    subprocess.run([str(BIN / "rerun"), "mcap", "convert", str(log), "-o", str(out)], check=True,
                   capture_output=True)


def in_process(log: Path, out: Path) -> None:
    from replayers.view import FileSink, export
    export(log, FileSink(out))


def import_rerun() -> None:
    """A fresh interpreter that loads rerun-sdk and exits: the SDK's start-up, which our command pays first."""
    subprocess.run([sys.executable, "-c", "import rerun"], check=True, capture_output=True)


def sent_chunks(log: Path, out: Path) -> list[Chunk]:
    """The chunks `export` sends for `log`, collected instead of sent (the file gets the rest)."""
    from replayers.view import FileSink, columns, export

    chunks: list[Chunk] = []
    send = columns.Chunk.send
    columns.Chunk.send = lambda self, rec: chunks.append(self)  # type: ignore[method-assign]  # collects instead of sending, for the measurement
    try:
        export(log, FileSink(out))
    finally:
        columns.Chunk.send = send  # type: ignore[method-assign]  # restoring the patch
    return chunks


def sdk_write(chunks: list[Chunk], out: Path) -> None:
    """The SDK writing an .rrd of ready chunks (rr.send_columns into a file sink, footer,
    the old file replaced): what saving the view costs rerun-sdk alone."""
    from replayers.view import FileSink, default_blueprint

    sink = FileSink(out)
    rec = sink.open("sdk-write", default_blueprint([]))
    for chunk in chunks:
        chunk.send(rec)
    sink.close(rec, "sdk-write", True)


def main(argv: list[str] | None = None) -> list[dict[str, object]]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--big", action="store_true", help="also the 1,300-step (1 GB) log")
    ap.add_argument("--rounds", type=int, default=smoke_or(7, 1))      # smoke: one round
    args = ap.parse_args(argv if argv is not None else [])
    compile_packages()
    k, side = smoke_or((200, 512), (5, 64))         # smoke: 5-step 64² synthetic logs
    suffix = smoke_or("", f"_{side}")
    cases = [("demo_episode", 0, False), (f"read_{k}{suffix}", k, False), (f"view_{k}_noise{suffix}", k, True)] + (
        [("big_1300_noise", 1300, True)] if args.big else [])
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        a, b = Path(tmp) / "ours.rrd", Path(tmp) / "base.rrd"
        for name, steps, noise in cases:
            if name == "demo_episode":
                log = SAMPLE
                from owmm_logs.reader import EpisodeReader
                with EpisodeReader(log) as r:
                    n = len(r)
                label = f"the committed sample, {n} steps 512² ({log.stat().st_size / 2**20:.1f} MiB)"
            else:
                log = synthetic_log(name, steps=steps, noise=noise, width=side, height=side)
                label = f"{steps} steps {side}² {'noise' if noise else 'flat'} ({log.stat().st_size / 2**20:.0f} MiB)"
            fns: dict[str, Callable[[], object]] = {"ours": partial(ours, log, a), "base": partial(baseline, log, b)}
            if name == f"view_{k}_noise{suffix}":
                in_process(log, a)      # warm: imports, the URDF, the page cache
                fns["lib"] = partial(in_process, log, a)
                fns["import"] = import_rerun
                fns["write"] = partial(sdk_write, sent_chunks(log, a), a)
            rounds = max(2, args.rounds // 3) if steps > 200 else args.rounds
            walls: dict[str, list[float]] = {}
            best = alternate(fns, rounds, walls)
            (w_ours, c_ours), (w_base, c_base) = best["ours"], best["base"]
            paired = statistics.median(a / b for a, b in zip(walls["ours"], walls["base"]))
            large = log.stat().st_size >= LARGE_BYTES
            results.append(report(f"owmm view --save vs rerun mcap convert, {label}, wall",
                                  w_ours, w_base, RATIO_TARGET if large else "", w_ours / w_base))
            # For information (the target is on the best rounds): the two commands of one
            # round run back to back, so their ratio sees one state of the machine.
            print(f"  the same, median of the {rounds} rounds' own ratios: {paired:.2f}×")
            results[-1]["paired_median_ratio"] = paired
            results.append(report(f"owmm view --save vs rerun mcap convert, {label}, CPU",
                                  c_ours, c_base, "", c_ours / c_base))
            if name == "demo_episode":
                ok = w_ours <= SAMPLE_TARGET_S
                print(f"owmm view --save of the sample, wall: {w_ours:.2f} s (target ≤ {SAMPLE_TARGET_S} s)")
                results.append({"bench": "owmm view --save of the committed sample, wall", "value": w_ours, "unit": "s",
                                "target": f"≤ {SAMPLE_TARGET_S} s", "ok": ok})
            if "lib" in best:
                w_lib, c_lib = best["lib"]
                results.append(report(f"export() in a warm process vs rerun mcap convert, {label}, wall",
                                      w_lib, w_base, "", w_lib / w_base))
                # What rerun-sdk alone costs the command, whatever our code does: loading it
                # in a fresh interpreter, and writing the same chunks, ready-made, to a file.
                w_imp, w_write = best["import"][0], best["write"][0]
                print(f"  rerun-sdk alone, for information: import {w_imp * 1e3:.0f} ms + writing the view's chunks "
                      f"{w_write * 1e3:.0f} ms = {(w_imp + w_write) * 1e3:.0f} ms, "
                      f"{(w_imp + w_write) / w_base:.2f}× the converter; the rest of ours: "
                      f"{(w_ours - w_imp - w_write) * 1e3:.0f} ms")
                results[-1].update(sdk_import_s=w_imp, sdk_write_s=w_write)
    return results


if __name__ == "__main__":
    main(sys.argv[1:])
