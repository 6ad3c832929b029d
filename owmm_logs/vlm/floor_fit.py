"""The fitted floors' fit: what a blind agent learns from a train set, and nothing else.

Two trivial agents are fitted on an exported train dataset (`owmm export-sft`'s folder)
and replayed on other inputs (`baseline:constant?fit=DIR`, `baseline:history?fit=DIR`,
`owmm replay --floor --floor-fit DIR`):

* the **best constant point** per box action (pick, place, nav_to_point): the point whose
  mean distance to the train labels' box centres is least — so the one constant answer
  with the highest mean paper score ``1 − d/diag`` on train. It is the geometric median
  of the centres (Weiszfeld's iteration from their mean), then the best of the four
  integer points around it, kept 10 units inside the image so that its 20-unit box is;
  a kind without train labels gets the image centre. For a frame search the constant is
  the most frequent ground-truth frame (ties: the lower index; none: frame 1).
* the **history-only decision**: the most frequent ground-truth action of each exact
  prompt history string on train (ties: in `contract.ACTIONS` order); a history not seen
  on train gets the most frequent action overall.
* the same with the task's names masked (`masked_history`): the object and the two
  receptacles the instruction names are replaced in the history by placeholders, so that
  one table entry serves every episode whose history is the same sentence
  (`baseline:history-masked?fit=DIR`). Fixed phase sentences, as the authors' histories,
  give this agent most decisions.

`fit_floors` is the pure fit over (ground truth, history) pairs — what the tests and the
export's in-sample floors (stats.json ``validity``) use; `load_fit` reads a dataset's
``samples.jsonl`` (each line's ``ground_truth`` and the logged request's ``history``;
a dataset exported in shards: every ``shard-*/samples.jsonl`` in order) and caches the
fit per file version. A missing or unreadable dataset is one `ModelSpecError` naming
the file.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from owmm_logs.agent.parse import BOX_ACTIONS
from owmm_logs.agent.types import GroundTruth
from owmm_logs.contract import ACTIONS
from owmm_logs.errors import ModelSpecError

SAMPLES = "samples.jsonl"
META = "meta.json"
SAMPLE_SCHEMA = "owmm.sft_sample/1"
"""An export's sample file, completion marker and sample schema (replayers/sft/dataset_files.py
names the same; tests/test_floors.py checks that they agree)."""

CONSTANT_HALF = 10
"""The constant agents answer a box this many units either side of their point (20 wide)."""
DEFAULT_POINT = (500, 500)


@dataclass(frozen=True)
class FloorFit:
    """A fit: the constant point per box action, the constant frame, the history table."""
    points: Mapping[str, tuple[int, int]]
    frame: int
    actions: Mapping[str, str]               # exact history string → most frequent action
    default_action: str
    masked_actions: Mapping[str, str] = field(default_factory=dict)   # masked history → action
    samples: int = 0
    labels: Mapping[str, int] = field(default_factory=dict)   # train samples per action
    dataset: str = ""
    digest: str = ""                          # sha256 of the samples file(s), hex

    def action_for(self, history: str) -> str:
        return self.actions.get(history, self.default_action)

    def masked_action_for(self, history: str, task: str) -> str:
        return self.masked_actions.get(masked_history(history, task), self.default_action)

    def box(self, action: str) -> tuple[float, float, float, float]:
        return constant_box(self.points.get(action, DEFAULT_POINT))

    def summary(self) -> dict[str, Any]:
        """What a run records of its fit (no history table: it may be large)."""
        return {"dataset": self.dataset, "samples": self.samples, "digest": self.digest[:16],
                "points": {a: list(self.points[a]) for a in BOX_ACTIONS if a in self.points},
                "frame": self.frame, "histories": len(self.actions), "masked_histories": len(self.masked_actions),
                "default_action": self.default_action}


def constant_box(point: Sequence[float]) -> tuple[float, float, float, float]:
    x, y = float(point[0]), float(point[1])
    return (x - CONSTANT_HALF, y - CONSTANT_HALF, x + CONSTANT_HALF, y + CONSTANT_HALF)


def _mean_distance(p: tuple[float, float], pts: Any) -> float:
    return float(np.hypot(pts[:, 0] - p[0], pts[:, 1] - p[1]).mean())


def constant_point(centres: Sequence[tuple[float, float]]) -> tuple[int, int]:
    """The integer point (10–990 on both axes) of least mean distance to `centres`, found
    as their geometric median (see the module docstring); the image centre for none."""
    if not len(centres):
        return DEFAULT_POINT
    pts = np.asarray(centres, dtype=float).reshape(-1, 2)
    g = pts.mean(axis=0)
    for _ in range(500):                      # Weiszfeld
        w = 1.0 / np.maximum(np.hypot(pts[:, 0] - g[0], pts[:, 1] - g[1]), 1e-9)
        nxt = (pts * w[:, None]).sum(axis=0) / w.sum()
        moved = float(np.hypot(*(nxt - g)))
        g = nxt
        if moved < 1e-7:
            break
    lo, hi = CONSTANT_HALF, 1000 - CONSTANT_HALF
    gx, gy = float(g[0]), float(g[1])
    candidates = sorted({(min(max(cx, lo), hi), min(max(cy, lo), hi))
                         for cx in (math.floor(gx), math.ceil(gx)) for cy in (math.floor(gy), math.ceil(gy))})
    return min(candidates, key=lambda c: (_mean_distance(c, pts), c))


def majority(counts: Mapping[str, int]) -> str:
    """The most frequent action of a count (ties in `ACTIONS` order; none: the first)."""
    order = {a: i for i, a in enumerate(ACTIONS)}
    if not counts:
        return ACTIONS[0]
    return min(counts, key=lambda a: (-counts[a], order.get(a, len(order)), a))


def history_table(pairs: Iterable[tuple[str, str]]) -> tuple[dict[str, str], str, dict[str, Counter[str]]]:
    """(history → most frequent action, the most frequent action overall, the counts) of
    (history, ground-truth action) pairs."""
    by_history: dict[str, Counter[str]] = {}
    overall: Counter[str] = Counter()
    for history, action in pairs:
        by_history.setdefault(history, Counter())[action] += 1
        overall[action] += 1
    return {h: majority(c) for h, c in sorted(by_history.items())}, majority(overall), by_history


_TASK = re.compile(r"^Move (?P<object>.+?) ?from the (?P<source>.+?) to the (?P<goal>.+?)\.?$")


def masked_history(history: str, task: str) -> str:
    """`history` with the names of `task` (``Move {object} from the {source} to the
    {goal}.``) replaced by ``<object>``, ``<source>``, ``<goal>`` (longest name first); the
    history unchanged when the task is not of that form."""
    m = _TASK.match(task.strip()) if task else None
    if m is None:
        return history
    names = sorted(((m.group(k).strip(), f"<{k}>") for k in ("object", "source", "goal")), key=lambda kv: -len(kv[0]))
    for name, mark in names:
        if name:
            history = history.replace(name, mark)
    return history


def fit_floors(samples: Iterable[tuple[GroundTruth, str] | tuple[GroundTruth, str, str]], *, dataset: str = "",
               digest: str = "") -> FloorFit:
    """The fit of (ground truth, prompt history[, task]) samples (without a task, the
    masked table is the exact one)."""
    centres: dict[str, list[tuple[float, float]]] = {a: [] for a in BOX_ACTIONS}
    frames: Counter[int] = Counter()
    pairs: list[tuple[str, str]] = []
    labels: Counter[str] = Counter()
    masked: list[tuple[str, str]] = []
    for item in samples:
        gt, history = item[0], item[1]
        task = item[2] if len(item) > 2 else ""
        pairs.append((history or "", gt.action))
        masked.append((masked_history(history or "", task or ""), gt.action))
        labels[gt.action] += 1
        if gt.action in centres and gt.box is not None:
            x1, y1, x2, y2 = gt.box
            centres[gt.action].append(((x1 + x2) / 2.0, (y1 + y2) / 2.0))
        elif gt.action == "search_scene_frame" and gt.frame is not None:
            frames[int(gt.frame)] += 1
    actions, default, _ = history_table(pairs)
    masked_actions, _, _ = history_table(masked)
    frame = min(frames, key=lambda f: (-frames[f], f)) if frames else 1
    return FloorFit(points={a: constant_point(centres[a]) for a in BOX_ACTIONS}, frame=frame, actions=actions,
                    default_action=default, masked_actions=masked_actions, samples=len(pairs),
                    labels={a: labels[a] for a in ACTIONS}, dataset=dataset, digest=digest)


# --- reading a dataset ----------------------------------------------------------------
def _fail(path: Path, problem: str) -> ModelSpecError:
    return ModelSpecError(f"{path}: {problem} (a floor is fitted on a dataset folder written by "
                          f"`owmm export-sft`)")


def sample_files(root: Path) -> list[Path]:
    """The samples file(s) of a dataset folder, or a `ModelSpecError` naming what is missing."""
    if not root.exists():
        raise _fail(root, "no such dataset folder")
    if not root.is_dir():
        raise _fail(root, "not a folder")
    if (root / SAMPLES).is_file():
        if not (root / META).is_file():
            raise _fail(root / META, "missing: an incomplete export")
        return [root / SAMPLES]
    shards = sorted(p / SAMPLES for p in root.iterdir() if p.is_dir() and (p / SAMPLES).is_file())
    if not shards:
        raise _fail(root / SAMPLES, "no such file")
    return shards


def _read(files: Sequence[Path]) -> tuple[list[tuple[GroundTruth, str, str]], str]:
    h = hashlib.sha256()
    out: list[tuple[GroundTruth, str, str]] = []
    for path in files:
        try:
            with open(path, "rb") as f:
                for n, line in enumerate(f, start=1):
                    h.update(line)
                    if not line.strip():
                        continue
                    try:
                        rec = json.loads(line)
                        if not isinstance(rec, dict) or rec.get("schema") != SAMPLE_SCHEMA:
                            raise ValueError(f"not an {SAMPLE_SCHEMA} record")
                        gt = GroundTruth.from_json(rec.get("ground_truth"))
                        if gt is None or gt.action not in ACTIONS:
                            raise ValueError("no ground-truth action")
                        history = (rec.get("request") or {}).get("history") or ""
                        task = (rec.get("request") or {}).get("task") or ""
                        if not isinstance(history, str) or not isinstance(task, str):
                            raise ValueError("the request's history or task is not a string")
                    except (ValueError, TypeError, AttributeError) as exc:
                        raise _fail(path, f"line {n}: {' '.join(str(exc).split())[:120]}") from None
                    out.append((gt, history, task))
        except OSError as exc:
            raise _fail(path, f"unreadable ({exc.strerror or exc})") from None
    if not out:
        raise _fail(files[0], "holds no sample")
    return out, h.hexdigest()


@lru_cache(maxsize=4)
def _cached_fit(dataset: str, versions: tuple[tuple[str, int, int], ...]) -> FloorFit:
    samples, digest = _read([Path(p) for p, _, _ in versions])
    return fit_floors(samples, dataset=dataset, digest=digest)


def load_fit(dataset: str | Path) -> FloorFit:
    """The fit of an exported dataset folder (cached while its samples files are unchanged)."""
    files = sample_files(Path(dataset))
    versions = []
    for p in files:
        st = p.stat()
        versions.append((str(p.resolve()), st.st_size, st.st_mtime_ns))
    return _cached_fit(str(dataset), tuple(versions))
