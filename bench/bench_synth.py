"""Synthesis throughput: `owmm record` of the same 8 oracle episodes with 1 worker, 2 workers
and Ray (local), in one run; byte-identical logs across the three; and the projection of
the paper's 21,046-episode synthesis from the measured per-episode cost.

    python bench/bench_synth.py [--episodes 8] [--size 512] [--max-steps 30] [--rounds 2] [--cluster-cores 64]

* speed-up of 2 workers over 1 — bar ≥ 1.8× (on a 2-core machine, the whole machine);
* Ray local against the 2-worker pool — bar: within 10 % (pool wall / Ray wall ≥ 0.9);
* the logs of the three runs are the same bytes (the run fails otherwise).

The 1- and 2-worker runs alternate for `--rounds` rounds and the best of each counts, so
that the machine's drift reaches both alike. Alongside, the machine's own ceiling for the
speed-up: the same serial run started twice at once as two independent processes (no
pool, no scheduling, the same work on each core); twice the serial rate over theirs is
the most any engine of two processes can get from this machine. It is printed, not held
to the bar.

Exit 0 when every bar is met, 1 otherwise. Figures from a machine that other work shares
say little about the ratios: the run prints the cores other processes kept busy.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import TypedDict

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from bench._common import smoke, smoke_or
from recorders.engines import pool_context
from recorders.record import RecordSpec, record_episodes

ROOT = Path(__file__).resolve().parent.parent

PAPER_EPISODES = 21_046


def _cpu_busy_s() -> float:
    fields = [int(v) for v in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
    return (sum(fields[:8]) - fields[3] - fields[4]) / os.sysconf("SC_CLK_TCK")


def _own_cpu_s() -> float:
    a, b = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return a.ru_utime + a.ru_stime + b.ru_utime + b.ru_stime


def _busy_cores(seconds: float = 2.0) -> float:
    """Cores the rest of the machine keeps busy while this bench waits (the workers of a
    fork server or of Ray are not this process's children, so the load is sampled idle)."""
    busy0, own0 = _cpu_busy_s(), _own_cpu_s()
    time.sleep(seconds)
    return max(0.0, (_cpu_busy_s() - busy0) - (_own_cpu_s() - own0)) / seconds


class _Engine(TypedDict, total=False):
    """How a run records: with local workers, or on a Ray cluster (its address)."""
    workers: int
    ray: str


def run(spec: RecordSpec, out: Path, ray: str | None = None, workers: int = 1
        ) -> tuple[float, float, dict[str, bytes], dict]:
    """(wall s, cores busy elsewhere just before, the files, the episodic table) of one run:
    in this process, or (`ray`: a cluster address) in a child connected to that cluster —
    a Ray driver keeps threads, and this process must stay one a pool may fork from."""
    others = _busy_cores(smoke_or(2.0, 0.1))     # smoke: a glance, not 2 s a run
    if ray is None:
        t = time.perf_counter()
        record_episodes(spec, out, progress=None, workers=workers)
        wall = time.perf_counter() - t
    else:
        p = subprocess.run([sys.executable, "-c", RAY_CHILD, ray, str(spec.episodes), str(spec.max_steps),
                            str(spec.width), str(out)], capture_output=True, text=True, cwd=ROOT)
        if p.returncode != 0:
            raise RuntimeError(f"the Ray run failed: {p.stderr.strip()[-300:]}")
        wall = float(p.stdout.strip().splitlines()[-1])
    files = {p.name: p.read_bytes() for p in sorted(out.glob("*.mcap"))}
    files["episodic.json"] = (out / "episodic.json").read_bytes()
    return wall, others, files, json.loads(files["episodic.json"])


RAY_CHILD = r"""
import logging, sys, time
from pathlib import Path
import ray
from recorders.record import RecordSpec, record_episodes
address, episodes, steps, size, out = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4]), Path(sys.argv[5])
ray.init(address=address, log_to_driver=False, logging_level=logging.ERROR)
t = time.perf_counter()
record_episodes(RecordSpec("oracle", "train", 0, episodes, steps, size, size), out, progress=False, ray=address,
                workers=2)
print(time.perf_counter() - t)
"""


SERIAL_CHILD = r"""
import sys, time
from pathlib import Path
from recorders.record import RecordSpec, record_episodes
episodes, steps, size, out = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]), Path(sys.argv[4])
t = time.perf_counter()
record_episodes(RecordSpec("oracle", "train", 0, episodes, steps, size, size), out, progress=False)
print(time.perf_counter() - t)
"""


def side_by_side(spec: RecordSpec, root: Path) -> float:
    """The mean wall time of the serial run when two copies of it run at once, each an
    independent process recording every episode (imports done before its clock starts)."""
    procs = [subprocess.Popen([sys.executable, "-c", SERIAL_CHILD, str(spec.episodes), str(spec.max_steps),
                               str(spec.width), str(root / f"copy{i}")], stdout=subprocess.PIPE, text=True,
                              cwd=ROOT) for i in range(2)]
    walls = []
    for p in procs:
        out, _ = p.communicate()
        if p.returncode != 0:
            raise RuntimeError("a side-by-side copy failed")
        walls.append(float(out.strip().splitlines()[-1]))
    return sum(walls) / len(walls)


def _start_ray() -> tuple[subprocess.Popen[bytes], str, float]:
    """Start a local cluster (`ray start --head --block`, its own processes, stopped with
    it) and warm its two workers before the timed runs, as a long synthesis on a running
    cluster (`--ray HOST:PORT`) finds them: start-up is paid once per cluster, not per run.
    Returns the head process, the address and the time it took (printed)."""
    import socket
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    t = time.perf_counter()
    head = subprocess.Popen([str(Path(sys.executable).parent / "ray"), "start", "--head", "--block",
                             "--node-ip-address", "127.0.0.1", "--port", str(port), "--num-cpus", str(_cores()),
                             "--include-dashboard", "false", "--disable-usage-stats"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    address = f"127.0.0.1:{port}"
    warm = r"""
import logging, sys, time, ray
ray.init(address=sys.argv[1], log_to_driver=False, logging_level=logging.ERROR)
ray.get([ray.remote(lambda i: time.sleep(0.5) or i).remote(i) for i in range(2)])
"""
    subprocess.run([sys.executable, "-c", warm, address], check=True, capture_output=True, cwd=ROOT, timeout=120)
    return head, address, time.perf_counter() - t


def _stop_ray(head: subprocess.Popen[bytes], address: str) -> None:
    head.terminate()          # `--block`: the head stops the cluster's processes with it
    try:
        head.wait(timeout=60)
    except subprocess.TimeoutExpired:
        head.kill()
        head.wait()
    # `ray start` names its cluster in /tmp/ray/ray_current_cluster for later drivers to
    # join, and a stopped head leaves the name: remove it when it is ours (what `ray stop` does).
    current = Path(tempfile.gettempdir()) / "ray" / "ray_current_cluster"
    try:
        if current.read_text().strip().endswith(":" + address.rsplit(":", 1)[1]):
            current.unlink()
    except OSError:
        pass


def _cores() -> int:
    return len(os.sched_getaffinity(0))


def main(argv: list[str] | None = None) -> dict[str, object]:
    """Run the bench (`argv`: its options; none when `bench/run_all.py` calls it)."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    # smoke: 2 episodes (one per worker) of 3 steps at 64², one round, no Ray cluster
    ap.add_argument("--episodes", type=int, default=smoke_or(8, 2))
    ap.add_argument("--size", type=int, default=smoke_or(512, 64), help="head-camera width and height (px)")
    ap.add_argument("--max-steps", type=int, default=smoke_or(30, 3))
    ap.add_argument("--cluster-cores", type=int, default=64, help="cores of the Ray cluster in the projection")
    ap.add_argument("--rounds", type=int, default=smoke_or(2, 1),
                    help="alternating rounds of the 1- and 2-worker runs")
    ap.add_argument("--no-ray", action="store_true", default=smoke())
    a = ap.parse_args(argv if argv is not None else [])
    spec = RecordSpec("oracle", "train", 0, a.episodes, a.max_steps, a.size, a.size)
    root = Path(tempfile.mkdtemp(prefix="bench_synth_"))
    ok = True
    res: dict[str, object] = {"bench": "synth record", "episodes": a.episodes, "size": a.size}
    head = None
    try:
        engines: dict[str, _Engine] = {"1 worker": {"workers": 1}, "2 workers": {"workers": 2}}
        if not a.no_ray:
            head, address, start = _start_ray()
            engines["ray"] = {"ray": address}
        best = {k: (float("inf"), 0.0) for k in engines}      # engine → (wall, others busy)
        files: dict[str, dict[str, bytes]] = {}
        same = True
        names = list(engines)
        for r in range(max(1, a.rounds)):
            for k in names[r % len(names):] + names[:r % len(names)]:     # each round in another order
                out = root / k.replace(" ", "_")
                shutil.rmtree(out, ignore_errors=True)
                wall, others, files[k], got = run(spec, out, **engines[k])
                table = got           # the same table from every engine (the logs are)
                best[k] = min(best[k], (wall, others))
            same &= all(files[k] == files["1 worker"] for k in names)
        (w1, o1), (w2, o2) = best["1 worker"], best["2 workers"]
        ceiling_wall = side_by_side(spec, root / "ceiling")
        ceiling = 2 * w1 / ceiling_wall
        print(f"record {a.episodes} episodes {a.size}²: 1 worker {w1:.1f} s · 2 workers {w2:.1f} s (best of "
              f"{max(1, a.rounds)} rounds, the engines in turn) · speed-up {w1 / w2:.2f}× (bar ≥ 1.8×; {_cores()} cores;"
              f" workers started by {pool_context().get_start_method()}; other processes kept {o1:.2f} / {o2:.2f} cores busy"
              f" just before) · logs identical across "
              f"{', '.join(names)}: {same}")
        print(f"this machine's ceiling: two copies of the serial run side by side took {ceiling_wall:.1f} s each, "
              f"{ceiling_wall / w1:.2f}× the run alone: at most {ceiling:.2f}× for any 2 processes; the pool "
              f"reached {w1 / w2 / ceiling:.0%} of it")
        ok &= same and w1 / w2 >= 1.8
        res.update(w1_s=w1, w2_s=w2, speedup=w1 / w2, identical=same, ceiling=ceiling,
                   target="≥ 1.8×; ray within 10 %")
        if "ray" in best:
            wr, orr = best["ray"]
            print(f"record --ray {address} (2 in flight, on a started local cluster; starting it took {start:.1f} s): {wr:.1f} s"
                  f" · pool/ray {w2 / wr:.2f} (bar ≥ 0.90; others kept {orr:.2f} cores busy just before)")
            ok &= w2 / wr >= 0.9
            res.update(ray_s=wr, pool_over_ray=w2 / wr)
        steps = sum(e["steps"] for e in table["episodes"])
        per_ep = w1 / a.episodes
        print(f"measured: {per_ep:.2f} s per episode on one core ({steps / a.episodes:.1f} steps/episode, "
              f"{sum(e['outcome'] == 'success' for e in table['episodes'])}/{a.episodes} success)")
        # Episodes are independent jobs: the wall time divides by the cores, at the
        # parallel efficiency this run measured (2 workers on 2 cores) or, ideally, 1.
        eff = min(1.0, (w1 / w2) / 2)
        one_core_h = PAPER_EPISODES * per_ep / 3600
        for label, cores in (("1 core", 1), (f"this machine ({_cores()} cores)", _cores()),
                             (f"a {a.cluster_cores}-core Ray cluster", a.cluster_cores)):
            ideal = one_core_h / cores
            measured = one_core_h / (cores * eff) if cores > 1 else one_core_h
            print(f"projection, the paper's {PAPER_EPISODES:,} episodes on {label}: {ideal:.1f} h at linear scaling"
                  + (f", {measured:.1f} h at this run's parallel efficiency ({eff:.2f})" if cores > 1 else ""))
            res[f"projection_h {label}"] = ideal
        res["episode_s"] = per_ep
    finally:
        shutil.rmtree(root, ignore_errors=True)
        if head is not None:
            _stop_ray(head, address)
    print("PASS" if ok else "FAIL: a bar is not met (see above)")
    res["ok"] = bool(ok)
    return res


if __name__ == "__main__":
    sys.exit(0 if main(sys.argv[1:])["ok"] else 1)
