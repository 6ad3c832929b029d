"""Typed backend options: what each model kind accepts, parsed and checked up front.

A backend option reaches a model either from the command line (``--model-option
KEY=VALUE``, a string) or from Python (``load_model(spec, key=value)``, a value). Both
go through this table, so a mistyped value (``read_timeout_s=abc``, ``max_tokens=1.5``)
is one `ModelSpecError` naming the option and what it takes — before any log is opened
or any server is asked — and never a traceback or a silently truncated number.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

from owmm_logs.errors import ModelSpecError


@dataclass(frozen=True)
class Option:
    """One backend option: its type, bounds and what it does (shown in errors)."""
    name: str
    type: type                      # int, float, str or bool
    help: str
    minimum: float | None = None    # inclusive
    positive: bool = False          # strictly > 0
    choices: tuple[str, ...] = ()
    nullable: bool = False          # may be given as null / None (meaning: the default)
    secret: bool = False            # may hold a credential (or a key pasted in place of a name): never recorded
    transport: bool = False         # how an answer is fetched (timeouts, retries, limits), not what it is

    def describe(self) -> str:
        if self.choices:
            return "one of " + ", ".join(self.choices)
        kind = {int: "an integer", float: "a number", str: "text", bool: "true or false"}[self.type]
        if self.positive:
            kind += " > 0"
        elif self.minimum is not None:
            kind += f" ≥ {self.minimum:g}"
        return kind

    def check(self, value: Any, where: str) -> Any:
        """`value` as this option's type, or a `ModelSpecError`: None where the option is
        nullable, a bool or a string (of `choices`, if any) as it is, a number converted
        (`_as_int`, `_as_float`) and then held to its bounds (`_in_bounds`)."""
        if value is None:
            if self.nullable:
                return None
            raise self._error(value, where)
        if self.type is bool:
            return self._as_bool(value, where)
        if self.type is str:
            return self._as_str(value, where)
        if self.type is int:
            value = self._as_int(value, where)
        elif self.type is float:
            value = self._as_float(value, where)
        if not self._in_bounds(value):
            raise self._error(value, where)     # shown as converted: 0.0 for an int option is 0
        return value

    def _error(self, value: Any, where: str) -> ModelSpecError:
        return ModelSpecError(f"{where}: option {self.name} must be {self.describe()}, not {_show(value)}")

    def _as_bool(self, value: Any, where: str) -> bool:
        if not isinstance(value, bool):
            raise self._error(value, where)
        return value

    def _as_str(self, value: Any, where: str) -> str:
        """A non-blank string, one of `choices` when the option has them."""
        if not isinstance(value, str) or not value.strip() or (self.choices and value not in self.choices):
            raise self._error(value, where)
        return value

    def _as_int(self, value: Any, where: str) -> int:
        """An int, or an integral float as an int (1.5 is not silently 1); never a bool."""
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self._error(value, where)
        if isinstance(value, float):
            if not value.is_integer():
                raise self._error(value, where)
            return int(value)
        return value

    def _as_float(self, value: Any, where: str) -> float:
        """A finite number as a float; never a bool."""
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise self._error(value, where)
        return float(value)

    def _in_bounds(self, value: float) -> bool:
        """Whether a number is > 0 when the option is `positive`, and ≥ its `minimum`."""
        if self.positive and value <= 0:
            return False
        return self.minimum is None or value >= self.minimum

    def parse(self, text: str, where: str) -> Any:
        """A command-line string as this option's type."""
        t = text.strip()
        if self.nullable and t.lower() in ("none", "null", ""):
            return None
        value: Any = t
        if self.type is bool:
            low = t.lower()
            if low in ("true", "1", "yes", "on"):
                value = True
            elif low in ("false", "0", "no", "off"):
                value = False
        elif self.type is int:
            for conv in (int, float):      # "1.5" reaches check as 1.5: refused, not truncated
                try:
                    value = conv(t)
                    break
                except ValueError:
                    pass
        elif self.type is float:
            try:
                value = float(t)
            except ValueError:
                value = t
        elif self.type is str and len(t) >= 2 and t[0] == t[-1] and t[0] in "\"'":
            value = t[1:-1]                 # a quoted string, as a shell user may write it
        return self.check(value, where)


def _show(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:40] + "…"


BOX_FORMAT = Option("box_format", str, "the box convention the model's answers are parsed in (default: the "
                    "input's: a dataset's labels, a log's record, else xyxy)", choices=("xywh", "xyxy"), nullable=True)
"""Every backend takes it: ``xyxy`` ``[[x1, y1, x2, y2]]`` as the prompt shows, or ``xywh``
``[[x, y, w, h]]`` as the authors' training labels (0–1000 units either way)."""

OPENAI_OPTIONS: tuple[Option, ...] = (
    Option("model", str, "the served model name (overrides #MODEL)"),
    Option("api_key_env", str, "the environment variable that holds the API key", secret=True),
    Option("seed", int, "the sampling seed sent with every request", minimum=0),
    Option("max_tokens", int, "most tokens in an answer", minimum=1),
    Option("layout", str, "how the prompt's text and images are laid out",
           choices=("auto", "interleaved", "placeholder")),
    Option("connect_timeout_s", float, "seconds to connect", positive=True, transport=True),
    Option("read_timeout_s", float, "seconds between two received bytes", positive=True, transport=True),
    Option("total_timeout_s", float, "seconds one attempt may take in all", positive=True, transport=True),
    Option("max_response_bytes", int, "largest response body accepted", minimum=1, transport=True),
    Option("retries", int, "attempts after the first on 429, 5xx and connection errors", minimum=0, transport=True),
    Option("backoff_s", float, "first wait between attempts", minimum=0, transport=True),
    Option("max_backoff_s", float, "longest wait between attempts", minimum=0, transport=True),
    Option("max_retry_after_s", float, "longest Retry-After honoured", minimum=0, transport=True),
    Option("max_inflight", int, "most requests in flight at once", minimum=1, transport=True),
    BOX_FORMAT,
)

HF_OPTIONS: tuple[Option, ...] = (
    Option("max_new_tokens", int, "most tokens generated per answer", minimum=1),
    Option("device", str, "torch device (default: cuda when available, else cpu)", nullable=True),
    Option("dtype", str, "torch dtype name, e.g. bfloat16 (default: the checkpoint's)", nullable=True),
    Option("name", str, "the name in the model id (default: folder name and digest)", nullable=True),
    BOX_FORMAT,
)

BY_KIND: Mapping[str, tuple[Option, ...]] = {"oracle": (BOX_FORMAT,), "baseline": (BOX_FORMAT,),
                                             "openai": OPENAI_OPTIONS, "hf": HF_OPTIONS,
                                             "modular": (BOX_FORMAT,), "cassette": (BOX_FORMAT,)}
"""The options of each backend kind; ``cassette`` is a replay-only cassette's (a recording
one takes its inner model's)."""


SECRET_OPTIONS = frozenset(o.name for table in BY_KIND.values() for o in table if o.secret)
"""Names never recorded, whichever backend (or Python caller) passes them."""
TRANSPORT_OPTIONS = frozenset(o.name for table in BY_KIND.values() for o in table if o.transport)
"""Names that change how an answer is fetched, not what it is: a resumed run may change them."""


def answering_options(recorded: Mapping[str, Any]) -> dict[str, Any]:
    """The part of recorded options (`recorded_options`) that decides what the model
    answers: two runs with equal answering options asked their model the same question
    the same way, whatever their timeouts, retries or concurrency."""
    return {k: v for k, v in recorded.items() if k not in TRANSPORT_OPTIONS}


def _table(kind: str) -> dict[str, Option]:
    return {o.name: o for o in BY_KIND.get(kind, ())}


def _unknown(kind: str, names: Iterable[str]) -> ModelSpecError:
    names = sorted(names)
    known = ", ".join(o.name for o in BY_KIND.get(kind, ())) or "none"
    return ModelSpecError(f"{kind} model: unknown option{'s' if len(names) > 1 else ''} "
                          f"{', '.join(names)} (known: {known})")


def check_options(kind: str, options: Mapping[str, Any]) -> dict[str, Any]:
    """Python-API options for a backend of `kind`, type-checked (ints stay ints; an
    integral float is accepted as an int, 1.5 is not)."""
    table = _table(kind)
    unknown = set(options) - set(table)
    if unknown:
        raise _unknown(kind, unknown)
    return {k: table[k].check(v, f"{kind} model") for k, v in options.items()}


def parse_option_items(kind: str, items: Iterable[str]) -> dict[str, Any]:
    """``KEY=VALUE`` strings (``--model-option``) as typed options of a `kind` backend."""
    table = _table(kind)
    out: dict[str, Any] = {}
    for item in items:
        key, eq, value = item.partition("=")
        key = key.strip()
        if not eq or not key:
            raise ModelSpecError(f"--model-option {_show(item)}: expected KEY=VALUE")
        if key not in table:
            raise _unknown(kind, [key])
        if key in out:
            raise ModelSpecError(f"--model-option {key} given twice")
        out[key] = table[key].parse(value, "--model-option")
    return out


def recorded_options(kind: str, options: Mapping[str, Any]) -> dict[str, Any]:
    """The options of a `kind` backend as an episode log records them: sorted by name,
    typed as `check_options` makes them (``max_tokens=512.0`` is 512), without those given
    as None (the default) and without secret ones (`SECRET_OPTIONS`, whichever backend).
    Their `answering_options` say whether two runs asked their model the same way. An option
    other than the kind's own (what a cassette passes on from Python) is kept as it is when
    JSON holds it, as its model id when it is a model object."""
    table = _table(kind)
    out: dict[str, Any] = {}
    for name in sorted(options):
        opt = table.get(name)
        if name in SECRET_OPTIONS:
            continue
        value = opt.check(options[name], f"{kind} model") if opt is not None else options[name]
        if value is None:
            continue
        if not isinstance(value, (str, int, float, bool)):
            model_id = getattr(value, "model_id", None)
            if not isinstance(model_id, str):
                raise ModelSpecError(f"{kind} model: option {name} cannot be recorded ({type(value).__name__})")
            value = model_id
        out[name] = value
    return out
