"""The command line's progress bars: the library reports progress as events
(`owmm_logs.jobs.ProgressEvent`) and never draws; `ProgressBar` turns them into a rich
display on stderr, one bar per task (a conversion's phases are tasks one after the other).

Each command keeps its own look (`RECORD`, `REPLAY`, `EXPORT`, `CONVERT`). A transient
display (record, convert) leaves nothing behind and shows nothing where stderr is not a
terminal; the others leave their final bar, also in a captured stderr (scripts and tests
read it there), unless the command's --no-progress turns them off.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from owmm_logs.jobs import ProgressEvent

if TYPE_CHECKING:       # rich loads when a bar is drawn
    from rich.console import Console
    from rich.progress import Progress, ProgressColumn, TaskID


@dataclass(frozen=True)
class BarStyle:
    """How one command's bar looks: its columns (built when the bar first shows),
    whether it vanishes when stopped, and whether a task's end stops the display (else it
    stops when the command leaves it)."""
    columns: Callable[[], tuple[ProgressColumn | str, ...]]
    transient: bool
    stop_on_done: bool = True

    @property
    def terminal_only(self) -> bool:
        """A transient bar shows only on a terminal: elsewhere rich would leave an empty line."""
        return self.transient


def _record_columns() -> tuple[ProgressColumn | str, ...]:
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )
    return (TextColumn("[bold]record[/bold] {task.description}"), BarColumn(), MofNCompleteColumn(),
            TextColumn("episodes · {task.fields[detail]}"), TimeElapsedColumn(), TextColumn("ETA"),
            TimeRemainingColumn())


def _steps_columns(label: str) -> Callable[[], tuple[ProgressColumn | str, ...]]:
    def columns() -> tuple[ProgressColumn | str, ...]:
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            TextColumn,
            TimeRemainingColumn,
        )
        return (TextColumn(label), BarColumn(), MofNCompleteColumn(), TextColumn("steps"), TimeRemainingColumn())
    return columns


def _phase_columns() -> tuple[ProgressColumn | str, ...]:
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        TextColumn,
        TimeRemainingColumn,
    )
    return (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn())


RECORD = BarStyle(_record_columns, transient=True)
REPLAY = BarStyle(_steps_columns("replay"), transient=False)
EXPORT = BarStyle(_steps_columns("[bold]export-sft[/bold]"), transient=False)
CONVERT = BarStyle(_phase_columns, transient=True, stop_on_done=False)


class ProgressBar:
    """A progress callback that draws `style` on `console` (default: stderr). Disabled, it
    draws nothing. Use it as a context manager, so that the display stops however the
    command ends."""

    def __init__(self, style: BarStyle, enabled: bool = True, console: Console | None = None) -> None:
        self.style = style
        self.enabled = enabled
        self._console = console
        self._display: Progress | None = None
        self._tasks: dict[str, TaskID] = {}

    def __call__(self, event: ProgressEvent) -> None:
        if not self.enabled:
            return
        if event.kind == "start":
            self._start(event)
            return
        task = self._tasks.get(event.description)
        if task is None or self._display is None:
            return
        self._display.update(task, total=event.total, completed=event.completed, detail=event.detail)
        if event.kind == "done" and self.style.stop_on_done:
            self.close()

    def _start(self, event: ProgressEvent) -> None:
        if self._display is None:
            from rich.console import Console
            from rich.progress import Progress
            console = self._console if self._console is not None else Console(stderr=True)
            if self.style.terminal_only and not console.is_terminal:
                self.enabled = False
                return
            self._display = Progress(*self.style.columns(), console=console, transient=self.style.transient)
            self._display.start()          # its refresh thread: the engine sends "start" after forking
        self._tasks[event.description] = self._display.add_task(event.description, total=event.total,
                                                                completed=event.completed, detail=event.detail)

    def close(self) -> None:
        """Stop the display (a transient one vanishes)."""
        if self._display is not None:
            self._display.stop()
            self._display = None
            self._tasks.clear()

    def __enter__(self) -> ProgressBar:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()
