"""The hand CDR decoders (`owmm_logs.cdr`) vs. the rosbags type store, on the messages of
the committed sample episode: per message (best of three passes over up to 200 messages
of each type), and the cold start of the types with a hand decoder of a fresh process — its first message of every type,
the type store's import and code generation included. Ratio = type store / hand; the
hand decoders earn their place where the ratio is ≥ 1 (per message, or cold)."""

from __future__ import annotations

import subprocess
import sys
import time
from collections import defaultdict
from collections.abc import Callable
from functools import partial
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))
from bench._common import best_of, smoke_or  # noqa: E402 - after the sys.path set-up above

SAMPLE = REPO / "sample_logs" / "demo_episode.mcap"

_COLD = """
import sys, time
from mcap.reader import make_reader
msgs = {}
with open(sys.argv[1], "rb") as f:
    for schema, _, m in make_reader(f).iter_messages():
        msgs.setdefault(schema.name, bytes(m.data))
wanted = set(sys.argv[3].split(","))       # the types with a hand decoder: both sides decode those
msgs = {k: v for k, v in msgs.items() if k in wanted}
t = time.perf_counter()
if sys.argv[2] == "hand":
    from owmm_logs import cdr
    for name, data in msgs.items():
        if cdr.decode(data, name) is None:
            raise SystemExit(f"no hand decoder for {name}")
else:
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS2_HUMBLE)
    for name, data in msgs.items():
        store.deserialize_cdr(data, name)
print(time.perf_counter() - t)
"""


def _messages() -> dict[str, list[bytes]]:
    from mcap.reader import make_reader
    out: dict[str, list[bytes]] = defaultdict(list)
    with SAMPLE.open("rb") as f:
        for schema, _, m in make_reader(f).iter_messages():
            if schema is None:          # a schemaless message names no type to decode
                continue
            if len(out[schema.name]) < smoke_or(200, 5):
                out[schema.name].append(bytes(m.data))
    return out


def _cold(which: str, types: list[str]) -> float:
    runs = [float(subprocess.run([sys.executable, "-c", _COLD, str(SAMPLE), which, ",".join(types)],
                                 capture_output=True, text=True, check=True, cwd=REPO).stdout)
            for _ in range(smoke_or(3, 1))]
    return min(runs)


def _decode_all(decode: Callable[[bytes, str], object], msgs: list[bytes], name: str) -> list[object]:
    return [decode(m, name) for m in msgs]


def main() -> list[dict[str, object]]:
    from owmm_logs import cdr, rosmsg
    store = rosmsg.typestore()
    results: list[dict[str, object]] = []
    ratios: list[float] = []            # per type, in the order of its row
    for name, msgs in sorted(_messages().items()):
        if name not in cdr.DECODERS:
            continue
        store.deserialize_cdr(msgs[0], name)           # the store generates its code once
        hand = best_of(partial(_decode_all, cdr.decode, msgs, name)) / len(msgs)
        base = best_of(partial(_decode_all, store.deserialize_cdr, msgs, name)) / len(msgs)
        ratio = base / hand
        ratios.append(ratio)
        print(f"{name}: hand {hand * 1e6:.1f} µs · type store {base * 1e6:.1f} µs · ratio {ratio:.2f}×")
        results.append({"bench": f"cdr {name}", "ours_s": hand, "baseline_s": base, "ratio": ratio,
                         "target": "≥ 1.0× per message or cold"})
    t0 = time.perf_counter()
    types = sorted(n for n in _messages() if n in cdr.DECODERS)   # the sample's other types have no hand decoder
    hand, base = _cold("hand", types), _cold("store", types)
    print(f"cold start, first message of every type: hand {hand * 1e3:.1f} ms · type store {base * 1e3:.1f} ms · "
          f"ratio {base / hand:.1f}× (target ≥ 1.0×; measured in {time.perf_counter() - t0:.1f} s)")
    results.append({"bench": "cdr cold start", "ours_s": hand, "baseline_s": base, "ratio": base / hand,
                    "target": "≥ 1.0×"})
    cold_ok = base / hand >= 1.0
    for r, ratio in zip(results[:-1], ratios):   # a type's figure is met per message, or by the cold start
        r["ok"] = ratio >= 1.0 or cold_ok
    return results


if __name__ == "__main__":
    main()
