"""Agentic data synthesis at scale: a run spec (TOML) → sharded, resumable logs and a manifest.

    [run]                       # every key optional
    policy = "oracle"
    max_steps = 30
    shard_size = 100            # episodes per shard folder
    renderer = "auto"
    max_hop_m = 1.8
    [camera]
    width = 512
    height = 512
    hfov = 90.0
    [variety]                   # scene variety (defaults: the generator's own ranges)
    object_kinds = 5
    receptacle_kinds = 8
    furniture_per_room = [2, 3]
    distractors = [2, 5]
    floor_distractors = [1, 3]
    [[splits]]
    name = "train"
    seeds = [0, 9999]           # first and last seed, inclusive
    [export]                    # the rules `owmm export-sft DIR/manifest.json` applies
    split = "train"
    nav_per_phase = 4

DIR/shard-00000/ holds the logs of one split's consecutive seeds and their episodic.json;
DIR/manifest.json lists every shard with its counts and a digest over its logs' digests,
and the export rules. Every episode is a job keyed by (split, seed), run by one engine
(processes or Ray) across all shards; a rerun of the same spec on the same DIR keeps what
is complete and valid and redoes the rest, so an interrupted run resumes to the same
manifest. The manifest is written last: its presence marks a complete run. An
`overwrite` run leaves DIR holding exactly what its manifest lists: it removes what an
earlier run wrote that this spec does not make (shards it has no shard for, logs of seeds
its shards do not hold, .partial and temporary files), and refuses, removing nothing, a
DIR that holds anything else.
"""

from __future__ import annotations

import hashlib
import json
import re
import tomllib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from owmm_logs.errors import OwmmError
from owmm_logs.files import LOCK_NAME, PARTIAL_SUFFIX, folder_lock, write_atomic
from owmm_logs.manifest import MANIFEST, MANIFEST_SCHEMA, file_sha256

from .choices import RENDERERS, SPLITS, spoken
from .engines import run_jobs
from .hops import MAX_HOP_M, MIN_HOP_M
from .pybullet_fetch.agent_loop import episode_id
from .pybullet_fetch.scenes import DEFAULT_VARIETY, Variety, VarietyError
from .record import (
    EPISODIC_JSON,
    EpisodeJob,
    RecordSpec,
    plan_jobs,
    record_job,
    write_episodic,
)

SPEC_COPY = "spec.json"
SHARD_PREFIX = "shard-"
# depth_tolerance: accepted from older specs, no effect (the visibility rule compares no depth).
EXPORT_KEYS = {"split": str, "all_steps": bool, "nav_per_phase": int, "depth_tolerance": float,
               "shuffle_frames": int, "shuffle": bool, "box_format": str}


class SynthSpecError(OwmmError):
    """A synthesis spec that cannot be run as written (names the file and the key)."""


class RunFolderError(OwmmError):
    """A run folder to redo holds something a synthesis run did not write (named): it is
    left as it is, and so is the rest of the folder."""


@dataclass(frozen=True)
class SplitRange:
    split: str
    first: int
    last: int


@dataclass(frozen=True)
class SynthSpec:
    splits: tuple[SplitRange, ...]
    policy: str = "oracle"
    max_steps: int = 30
    shard_size: int = 100
    renderer: str = "auto"
    max_hop_m: float = MAX_HOP_M
    width: int = 512
    height: int = 512
    hfov: float = 90.0
    variety: Variety = DEFAULT_VARIETY
    export: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        return {"policy": self.policy, "max_steps": self.max_steps, "shard_size": self.shard_size,
                "renderer": self.renderer, "max_hop_m": self.max_hop_m,
                "camera": {"width": self.width, "height": self.height, "hfov": self.hfov},
                "variety": self.variety.to_json(),
                "splits": [{"name": s.split, "seeds": [s.first, s.last]} for s in self.splits],
                "export": dict(sorted(self.export.items()))}

    def shards(self) -> list[RecordSpec]:
        """The shards in order: each split's seed range cut into `shard_size` pieces."""
        out = []
        for s in self.splits:
            for a in range(s.first, s.last + 1, self.shard_size):
                n = min(self.shard_size, s.last + 1 - a)
                out.append(RecordSpec(self.policy, s.split, a, n, self.max_steps, self.width, self.height,
                                      self.hfov, self.max_hop_m, self.variety, self.renderer))
        return out


def _take(table: Mapping[str, Any], key: str, kind: type, where: str, default: Any) -> Any:
    if key not in table:
        return default
    v = table[key]
    ok = isinstance(v, kind) and not (kind is int and isinstance(v, bool))
    if kind is float and isinstance(v, int) and not isinstance(v, bool):
        v, ok = float(v), True
    if not ok:
        raise SynthSpecError(f"{where}.{key} must be a {kind.__name__}, not {v!r}")
    return v


_RUN_KEYS = {"policy", "max_steps", "shard_size", "renderer", "max_hop_m"}
_CAMERA_KEYS = {"width", "height", "hfov"}
_TABLES = {"run", "camera", "variety", "splits", "export"}


def parse_spec(data: Mapping[str, Any], where: str = "spec") -> SynthSpec:
    """A SynthSpec from the TOML tables (SynthSpecError naming the bad key)."""
    _check_names(data, where)
    run = data.get("run", {})
    cam = data.get("camera", {})
    ranges = _split_ranges(data.get("splits"), where)
    variety = _variety(data.get("variety", {}), where)
    export = {k: _take(data.get("export", {}), k, t, "export", None) for k, t in EXPORT_KEYS.items()}
    spec = SynthSpec(
        splits=ranges, policy=_take(run, "policy", str, "run", "oracle"),
        max_steps=_take(run, "max_steps", int, "run", 30), shard_size=_take(run, "shard_size", int, "run", 100),
        renderer=_take(run, "renderer", str, "run", "auto"), max_hop_m=_take(run, "max_hop_m", float, "run", MAX_HOP_M),
        width=_take(cam, "width", int, "camera", 512), height=_take(cam, "height", int, "camera", 512),
        hfov=_take(cam, "hfov", float, "camera", 90.0), variety=variety,
        export={k: v for k, v in export.items() if v is not None})
    _check_export(spec.export, where)
    _check_run_values(spec, where)
    return spec


def _check_names(data: Mapping[str, Any], where: str) -> None:
    """Every table is known, [run], [camera] and [export] are tables, and their keys known."""
    for k in data:
        if k not in _TABLES:
            raise SynthSpecError(f"{where}: unknown table [{k}] (known: {', '.join(sorted(_TABLES))})")
    for name, table, keys in (("run", data.get("run", {}), _RUN_KEYS),
                              ("camera", data.get("camera", {}), _CAMERA_KEYS),
                              ("export", data.get("export", {}), set(EXPORT_KEYS))):
        if not isinstance(table, Mapping):
            raise SynthSpecError(f"{where}: [{name}] must be a table")
        for k in table:
            if k not in keys:
                raise SynthSpecError(f"{where}: unknown key {name}.{k} (known: {', '.join(sorted(keys))})")


def _split_ranges(splits: Any, where: str) -> tuple[SplitRange, ...]:
    """The [[splits]] entries: at least one, each a split name and an inclusive seed range."""
    if not isinstance(splits, list) or not splits:
        raise SynthSpecError(f"{where}: needs at least one [[splits]] entry with name and seeds = [first, last]")
    return tuple(_split_range(s, f"{where}: splits[{i}]") for i, s in enumerate(splits))


def _split_range(entry: Any, w: str) -> SplitRange:
    """One [[splits]] entry (`w` names it in errors)."""
    name = entry.get("name") if isinstance(entry, Mapping) else None
    if name not in SPLITS:
        raise SynthSpecError(f"{w}.name must be {spoken(SPLITS)}, not {name!r}")
    seeds = entry.get("seeds")
    if not _is_seed_range(seeds):
        raise SynthSpecError(f"{w}.seeds must be [first, last] with 0 <= first <= last, not {seeds!r}")
    return SplitRange(name, seeds[0], seeds[1])


def _is_seed_range(seeds: Any) -> bool:
    """Whether `seeds` is [first, last]: two integers (not booleans), 0 <= first <= last."""
    return (isinstance(seeds, list) and len(seeds) == 2
            and all(isinstance(x, int) and not isinstance(x, bool) for x in seeds) and 0 <= seeds[0] <= seeds[1])


def _variety(table: Any, where: str) -> Variety:
    """The [variety] knobs (SynthSpecError for an unknown or out-of-range one)."""
    try:
        return Variety.from_json(dict(table))
    except (VarietyError, TypeError) as e:
        raise SynthSpecError(f"{where}: [variety] {e}") from None


def _check_export(export: Mapping[str, Any], where: str) -> None:
    """The export rules' values are valid and do not contradict each other."""
    if export.get("box_format", "xywh") not in ("xywh", "xyxy"):
        raise SynthSpecError(f"{where}: export.box_format must be xywh or xyxy, not {export['box_format']!r}")
    if export.get("shuffle") is False and "shuffle_frames" in export:
        raise SynthSpecError(f"{where}: export.shuffle = false and export.shuffle_frames contradict each other")


def _check_run_values(spec: SynthSpec, where: str) -> None:
    """The run and camera values lie in their ranges."""
    if spec.renderer not in RENDERERS:
        raise SynthSpecError(f"{where}: run.renderer must be {spoken(RENDERERS)}, not {spec.renderer!r}")
    if not 1 <= spec.shard_size <= 1_000_000 or not 1 <= spec.max_steps <= 1000:
        raise SynthSpecError(f"{where}: run.shard_size must be >= 1 and run.max_steps 1 to 1000")
    if not (16 <= spec.width <= 4096 and 16 <= spec.height <= 4096 and 1.0 <= spec.hfov <= 170.0):
        raise SynthSpecError(f"{where}: camera width/height must be 16 to 4096 px, hfov 1 to 170 degrees")
    if not MIN_HOP_M <= spec.max_hop_m <= 10.0:
        raise SynthSpecError(f"{where}: run.max_hop_m must be {MIN_HOP_M} to 10")


def load_spec(path: Path) -> SynthSpec:
    try:
        with open(path, "rb") as f:
            data = tomllib.load(f)
    except FileNotFoundError:
        raise SynthSpecError(f"{path}: no such spec file") from None
    except tomllib.TOMLDecodeError as e:
        raise SynthSpecError(f"{path}: not valid TOML ({e})") from None
    except OSError as e:
        raise SynthSpecError(f"{path}: cannot read ({e.strerror})") from None
    return parse_spec(data, str(path))


def shard_name(i: int) -> str:
    return f"{SHARD_PREFIX}{i:05d}"


_SHARD = re.compile(re.escape(SHARD_PREFIX) + r"\d{5,}")
_LOG = r"(?:train|test)-\d{6,}\.mcap"             # an episode log (`episode_id`.mcap)
_SHARD_FILE = re.compile(rf"{_LOG}|{_LOG}\..+{re.escape(PARTIAL_SUFFIX)}|{re.escape(EPISODIC_JSON)}"
                         rf"|\.{re.escape(EPISODIC_JSON)}\..+\.tmp")   # and the remains of killed writers
_TOP_FILE = re.compile(rf"{re.escape(SPEC_COPY)}|{re.escape(MANIFEST)}|{re.escape(LOCK_NAME)}"
                       rf"|\.(?:{re.escape(SPEC_COPY)}|{re.escape(MANIFEST)})\..+\.tmp")


def _plain(path: Path, pattern: re.Pattern[str], is_dir: bool) -> bool:
    """Whether `path` is one of ours: named so, and a plain file or folder (not a link)."""
    return (pattern.fullmatch(path.name) is not None and not path.is_symlink()
            and (path.is_dir() if is_dir else path.is_file()))


def _foreign(path: Path) -> RunFolderError:
    return RunFolderError(f"{path}: not written by `owmm synth`; --overwrite removes only what a run wrote: "
                          "move it out or choose a new folder")


def leftovers(out_dir: Path, shards: list[RecordSpec]) -> tuple[list[Path], list[Path]]:
    """The files and then the shard folders of an earlier run in `out_dir` that a run of
    `shards` does not make (shard folders past its last, logs of seeds its shards do not
    hold, .partial and temporary files), sorted. Nothing but what a run writes may be
    there: anything else is a `RunFolderError` naming it (and nothing is removed)."""
    want = {shard_name(i): {f"{episode_id(rs.split, seed)}.mcap" for seed in rs.seeds} | {EPISODIC_JSON}
            for i, rs in enumerate(shards)}
    files: list[Path] = []
    folders: list[Path] = []
    for entry in sorted(out_dir.iterdir()):
        if _plain(entry, _TOP_FILE, is_dir=False):
            if entry.name.endswith(".tmp"):
                files.append(entry)
            continue
        if not _plain(entry, _SHARD, is_dir=True):
            raise _foreign(entry)
        keep = want.get(entry.name, set())
        for f in sorted(entry.iterdir()):
            if not _plain(f, _SHARD_FILE, is_dir=False):
                raise _foreign(f)
            if f.name not in keep:
                files.append(f)
        if entry.name not in want:
            folders.append(entry)
    return files, folders


def synthesize(spec: SynthSpec, out_dir: Path, *, workers: int = 1, ray: str | None = None,
               overwrite: bool = False, tick: Callable[[int, int], Callable[[dict[str, Any]], None]] | None = None,
               on_start: Callable[[], None] | None = None) -> dict[str, Any]:
    """Run `spec` into `out_dir` (resuming what an earlier run of the same spec left) and
    write the manifest. `overwrite` redoes every episode and first removes the `leftovers`
    of an earlier run (a `RunFolderError`, before anything changes, when the folder holds
    what a run does not write). `tick(total, done)` is called once and returns the
    per-episode tick; `on_start` once the workers exist (`run_jobs`: where a live progress
    bar starts its thread)."""
    with folder_lock(out_dir):
        copy = out_dir / SPEC_COPY
        want = spec.to_json()
        shards = spec.shards()
        stale: tuple[list[Path], list[Path]] = leftovers(out_dir, shards) if overwrite else ([], [])
        if copy.is_file() and not overwrite:
            _check_same_spec(copy, want, out_dir)
        (out_dir / MANIFEST).unlink(missing_ok=True)          # complete again only when this run is
        _remove(*stale)
        write_atomic(copy, (json.dumps(want, indent=2, sort_keys=True) + "\n").encode())
        plan = _plan(shards, out_dir, overwrite)
        step = tick(sum(rs.episodes for rs in shards), sum(len(r) for r in plan.rows.values())) if tick else None
        for row, model_id in run_jobs(plan.todo, record_job, spec.policy, workers=workers, ray=ray,
                                      on_start=on_start):
            plan.add(row, model_id)
            if step is not None:
                step(row)
        policy = plan.policies[0] if plan.policies else spec.policy
        entries = [_shard_entry(out_dir, i, rs, plan.rows[i], policy) for i, rs in enumerate(shards)]
        manifest = _manifest(want, policy, entries)
        write_atomic(out_dir / MANIFEST, (json.dumps(manifest, indent=2, sort_keys=True) + "\n").encode())
        return manifest


def _check_same_spec(copy: Path, want: dict[str, Any], out_dir: Path) -> None:
    """Refuse to resume a run of another spec (new export rules alone leave the logs as they are)."""
    try:
        have = json.loads(copy.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        have = {}
    if {k: v for k, v in have.items() if k != "export"} != {k: v for k, v in want.items() if k != "export"}:
        raise SynthSpecError(f"{out_dir}: holds a run of another spec ({copy}); choose a new folder or "
                             "pass --overwrite to redo it with this one")


def _remove(files: list[Path], folders: list[Path]) -> None:
    """Remove the `leftovers` of an earlier run: the files, then the (then empty) folders."""
    for f in files:
        f.unlink()
    for d in folders:
        d.rmdir()


@dataclass
class _Plan:
    """The episodes to record and the rows (episodic.json entries) of each shard so far."""
    todo: list[EpisodeJob] = field(default_factory=list)
    rows: dict[int, list[dict[str, Any]]] = field(default_factory=dict)      # shard index → rows
    policies: list[str] = field(default_factory=list)                        # the model id of each row
    shard_of: dict[tuple[str, int], int] = field(default_factory=dict)       # (split, seed) → shard index

    def add(self, row: dict[str, Any], model_id: str) -> None:
        """File the row of an episode just recorded under its shard."""
        split, seed = row["episode_id"].rsplit("-", 1)
        self.rows[self.shard_of[(split, int(seed))]].append(row)
        self.policies.append(model_id)


def _plan(shards: list[RecordSpec], out_dir: Path, overwrite: bool) -> _Plan:
    """Create the shard folders and plan each one's jobs, keeping its complete, valid logs."""
    plan = _Plan()
    for i, rs in enumerate(shards):
        folder = out_dir / shard_name(i)
        folder.mkdir(parents=True, exist_ok=True)
        jobs, kept = plan_jobs(rs, folder, overwrite, resume=True)
        plan.rows[i] = [r for r, _ in kept]
        plan.policies += [p for _, p in kept]
        for j in jobs:
            plan.shard_of[(j.split, j.seed)] = i
        plan.todo += jobs
    return plan


def _shard_entry(out_dir: Path, i: int, rs: RecordSpec, rows: list[dict[str, Any]], policy: str) -> dict[str, Any]:
    """Write shard `i`'s episodic.json and return its manifest entry (counts, log digests)."""
    folder = out_dir / shard_name(i)
    table = write_episodic(folder, rs, rows, policy)
    logs = {e["file"]: file_sha256(folder / e["file"]) for e in table["episodes"]}
    digest = hashlib.sha256("".join(f"{n} {d}\n" for n, d in sorted(logs.items())).encode()).hexdigest()
    return {"name": shard_name(i), "split": rs.split, "seeds": table["scene_seeds"],
            "episodes": len(table["episodes"]), "steps": sum(e["steps"] for e in table["episodes"]),
            "success": sum(e["outcome"] == "success" for e in table["episodes"]),
            "check_failures": sum(e["check"] != "ok" for e in table["episodes"]),
            "digest": digest, "logs": logs}


def _manifest(want: dict[str, Any], policy: str, entries: list[dict[str, Any]]) -> dict[str, Any]:
    """The run's manifest: the spec, the totals and a digest over the shards' digests."""
    return {"schema": MANIFEST_SCHEMA, "spec": want, "policy": policy,
            "episodes": sum(e["episodes"] for e in entries), "steps": sum(e["steps"] for e in entries),
            "success": sum(e["success"] for e in entries),
            "digest": hashlib.sha256("".join(e["digest"] + "\n" for e in entries).encode()).hexdigest(),
            "shards": entries}


__all__ = ["RunFolderError", "SynthSpec", "SynthSpecError", "leftovers", "load_spec", "parse_spec", "synthesize"]
