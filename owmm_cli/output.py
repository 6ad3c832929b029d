"""How commands print a report: JSON on request, else its text lines."""

from __future__ import annotations

import json
from collections.abc import Iterable
from typing import Any, Protocol

import typer

from owmm_logs.printable import printable


class Report(Protocol):
    def to_json(self) -> Any: ...

    def lines(self) -> Iterable[str]: ...


def print_report(report: Report, as_json: bool) -> None:
    """A command's report: `report.to_json()` as JSON, or its `lines()` as text."""
    if as_json:
        typer.echo(json.dumps(report.to_json(), indent=2, sort_keys=True))
    else:
        for line in report.lines():
            typer.echo(printable(line))
