"""The exporter's backlog policy: it waits for the recording stream only when the stream's
output falls `FLUSH_BYTES` behind what was sent (or when the sink cannot tell), so the
backlog stays bounded whatever the writer's speed, and a writer that keeps up is never
waited for."""

from __future__ import annotations

from collections.abc import Callable

import pytest

from replayers.view import recording
from replayers.view.columns import Chunk

BATCH = recording.FLUSH_BYTES


class Stream:
    """Stands in for the recording stream (the sender's only use of it: send and flush);
    the real stream is exercised by every export test. A flush returns once everything
    sent is written."""

    def __init__(self) -> None:
        self.flushes = 0
        self.sent = 0
        self.flushed = 0          # bytes sent up to the last flush

    def log(self, *args: object, **kwargs: object) -> None:
        pass

    def flush(self) -> None:
        self.flushes += 1
        self.flushed = self.sent


def run(batches: int, output: Callable[[int, int], int | None]) -> tuple[int, int]:
    """Send `batches` batches of half `FLUSH_BYTES` of images; `output(sent, flushed)` is
    the sink's size given the bytes sent so far and those sent up to the last flush.
    Returns (flushes, the largest backlog seen: bytes sent and not yet in the output)."""
    stream, worst = Stream(), 0
    sender = recording._Sender(stream, lambda: output(stream.sent, stream.flushed))  # type: ignore[arg-type]
    for _ in range(batches):
        stream.sent += BATCH // 2
        sender([Chunk("/ego/rgb", None, None, (), (), nbytes=BATCH // 2)])
        size = output(stream.sent, stream.flushed)
        worst = max(worst, stream.sent - (size if size is not None else stream.flushed))
    return stream.flushes, worst


def test_a_writer_that_keeps_up_is_never_waited_for() -> None:
    flushes, worst = run(20, lambda sent, flushed: sent - BATCH // 4)
    assert flushes == 0
    assert worst < BATCH


@pytest.mark.parametrize("output, least", [
    (lambda sent, flushed: flushed, 10),                        # stalled: nothing written since a flush
    (lambda sent, flushed: flushed + (sent - flushed) // 3, 4),  # writes a third of what comes in
    (lambda sent, flushed: None, 10),                           # a live viewer: no size to read
], ids=["stalled", "slow", "unknown"])
def test_a_slow_or_silent_writer_is_waited_for_so_the_backlog_stays_bounded(
        output: Callable[[int, int], int | None], least: int) -> None:
    flushes, worst = run(20, output)         # 10 × FLUSH_BYTES of images
    assert flushes >= least
    assert worst < 2 * BATCH


def test_compressed_output_counts_as_backlog() -> None:
    """Output half the size of its input looks like a writer half behind: it is flushed
    for, every few batches, rather than trusted to keep up."""
    flushes, worst = run(20, lambda sent, flushed: flushed + (sent - flushed) // 2)
    assert flushes >= 3
    assert worst < 2 * BATCH
