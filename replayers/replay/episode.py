"""Replay one episode log: stream its steps, ask the model, append each record.

This is the unit of work every execution mode runs — in this process, in a process
pool worker, or as a Ray task — so results are the same whichever runs it. It streams
the log (one step in memory, plus those waiting on the model), appends each finished
step's record to the episode's part file at once, and on a resumed run skips the steps
that file already holds with status ``ok`` (errors are asked again). When the pass is
over it writes the episode's replay layer from the part file.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
from concurrent.futures import FIRST_COMPLETED, Future, ThreadPoolExecutor, wait
from dataclasses import dataclass
from typing import Any

from owmm_logs.contract import EXPERT_HISTORY
from owmm_logs.episode import Step
from owmm_logs.errors import LogError
from owmm_logs.reader import EpisodeReader
from owmm_logs.vlm.base import Model
from replayers.replay.breaker import tripped
from replayers.replay.layer import write_layer
from replayers.replay.rundir import (
    JsonlAppender,
    RunDir,
    iter_latest_by_step,
    read_jsonl,
)
from replayers.replay.step import (
    OK,
    EpisodeContext,
    log_name,
    logged_history,
    replay_step,
)

Progress = Callable[[int], None]


@dataclass(frozen=True)
class EpisodeJob:
    """One episode to replay. `threads` bounds the steps of this episode that wait on
    the model at once (the run's --max-inflight, shared out among workers)."""
    log: str
    key: str                 # file name of its part file and layer
    run_dir: str
    steps: int               # steps in the log, for progress and balancing
    strict: bool = False
    threads: int = 1
    path: str = ""           # where to open the log (absolute, for workers elsewhere); "" = `log`
    dataset: str = ""        # an exported SFT dataset folder holding the episode instead of a log
    episode_id: str = ""     # the episode to replay from `dataset`


@dataclass(frozen=True)
class EpisodeOutcome:
    key: str
    log: str
    episode_id: str
    steps: int               # steps that have a record now
    replayed: int            # steps asked in this pass
    failure: str | None = None   # why the log could not be read (to its end)
    stopped: str | None = None   # why the circuit breaker ended the run here

    def to_json(self) -> dict[str, Any]:
        return {"key": self.key, "log": self.log, "episode_id": self.episode_id, "steps": self.steps,
                "replayed": self.replayed, "failure": self.failure, "stopped": self.stopped}


def _open(job: EpisodeJob) -> Any:
    """The job's source: an episode log, or an episode of an exported dataset."""
    if job.dataset:
        from replayers.sft.dataset import DatasetEpisode
        return DatasetEpisode(job.dataset, job.episode_id)
    return EpisodeReader(job.path or job.log)


def steps_with_history(reader: Any) -> Iterator[tuple[Step, str]]:
    """Each step with the history its question is rebuilt with: in a log, the previous
    step's logged summarization — or, in a log whose history is the expert's phase sentences
    (episode record ``history``: `EXPERT_HISTORY`, the oracle's recordings, as the authors'
    samples), the history its request logged; in a dataset, the history stored with each
    sample."""
    own = getattr(reader, "replay_steps", None)
    if own is not None:
        yield from own()
        return
    info = getattr(reader, "episode", None)
    phase_sentences = getattr(info, "extra", {}).get("history") == EXPERT_HISTORY
    history = ""
    for step in reader:
        request = step.request
        asked = request.get("history") if phase_sentences and isinstance(request, Mapping) else None
        yield step, asked if isinstance(asked, str) else history
        history = logged_history(step)


def run_episode(job: EpisodeJob, model: Model, progress: Progress | None = None) -> EpisodeOutcome:
    """Replay the steps of `job` not done yet; see the module docstring."""
    run = RunDir(job.run_dir)
    part, timings = run.part(job.key), run.part_timings(job.key)
    done = {r["step"] for r in read_jsonl(part) if r.get("status") == OK and isinstance(r.get("step"), int)}
    replayed = 0
    failure: str | None = None
    episode_id = job.key
    tick = progress or (lambda n: None)
    try:
        reader = _open(job)
    except LogError as exc:
        return EpisodeOutcome(job.key, job.log, episode_id, len(done), 0, str(exc))
    with reader, JsonlAppender(part) as out, JsonlAppender(timings) as tout:
        episode = reader.episode
        episode_id = episode.episode_id

        def emit(rec: dict[str, Any], timing: dict[str, Any]) -> None:
            out.write(rec)
            tout.write(timing)
            tick(1)

        pool = ThreadPoolExecutor(job.threads, thread_name_prefix="replay") if job.threads > 1 else None
        pending: set[Future[tuple[dict[str, Any], dict[str, Any]]]] = set()
        try:
            # the input's box convention: a dataset's labels' (its reader says), a log's record's
            ctx = EpisodeContext.of(job.log, episode, reader.scene_frames, getattr(reader, "box_format", None))
            for step, history in steps_with_history(reader):
                if tripped(model) is not None:     # the model is down: ask nothing more
                    break
                if step.index in done:
                    tick(1)
                else:
                    replayed += 1
                    if pool is None:
                        emit(*replay_step(ctx, step, history, model, job.strict))
                    else:
                        pending.add(pool.submit(replay_step, ctx, step, history, model, job.strict))
                        if len(pending) >= job.threads:
                            finished, pending = wait(pending, return_when=FIRST_COMPLETED)
                            for fut in finished:
                                emit(*fut.result())
        except LogError as exc:
            failure = str(exc)
        except BaseException:
            if pool is not None:       # interrupted: what finished is on disk already
                pool.shutdown(wait=False, cancel_futures=True)
            raise
        if pending:
            for fut in sorted(wait(pending).done, key=lambda f: f.result()[0]["step"]):
                emit(*fut.result())
        if pool is not None:
            pool.shutdown(wait=True)
    count = [0]

    def records() -> Iterator[dict[str, Any]]:       # streamed: one record in memory at a time
        for rec in iter_latest_by_step(part):
            count[0] += 1
            yield rec
    write_layer(run.layer(job.key), episode, log_name(job.log), model.model_id, records())
    return EpisodeOutcome(job.key, job.log, episode_id, count[0], replayed, failure, tripped(model))
