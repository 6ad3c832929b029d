"""Model spec strings: the one-string names of model backends (docs/design.md §6).

Grammar::

    oracle
    baseline:center | baseline:random[?seed=<int>] | baseline:random-frame[?seed=<int>] | baseline:blob
    baseline:constant?fit=<dataset-dir> | baseline:history?fit=<dataset-dir> | baseline:history-masked?fit=<dataset-dir>
    openai:<base-url>[#<model>]        base-url includes the API root, e.g. http://127.0.0.1:23333/v1
    hf:<path>                          a local transformers checkpoint directory
    cassette:<dir>[?<key>=<value>[&<key>=<value>...]]
    modular:planner=<spec>,grounder=robopoint:<spec>|pivot:<spec>

``fit=`` (a fitted floor's train dataset, an `owmm export-sft` folder) runs verbatim to
the end of the string, so a path may hold ``?``, ``&`` and ``#``.

A modular spec is the paper's modular baseline: a planner model and an affordance
grounder (RoboPoint or PIVOT) behind it. ``grounder=`` comes last and runs verbatim to
the end, e.g. ``modular:planner=openai:https://api.openai.com/v1#gpt-4o,grounder=pivot:openai:https://api.openai.com/v1#gpt-4o``.

Cassette options are ``mode`` (``replay`` | ``record-new`` | ``record-all``) and
``model`` (the inner model's spec, for recording). ``model=`` must come last: its
value runs verbatim to the end of the string, so an inner spec may hold ``?``, ``&``
and ``#`` without escaping, e.g.
``cassette:out/cas?mode=record-new&model=openai:http://127.0.0.1:23333/v1#owmm-vlm``.

Parsing is pure (no I/O, no imports of heavy backends) so the command line can reject
a bad spec before it opens a log. Every failure is a one-line `ModelSpecError`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Literal, get_args
from urllib.parse import urlsplit

from owmm_logs.errors import ModelSpecError

Kind = Literal["oracle", "baseline", "openai", "hf", "cassette", "modular"]

CassetteMode = Literal["replay", "record-new", "record-all"]
CASSETTE_MODES: tuple[CassetteMode, ...] = get_args(CassetteMode)
CASSETTE_OPTIONS = ("mode", "model")

PLAIN_BASELINES = ("center", "blob", "colour-word")
"""The baselines that take no option."""
SEEDED_BASELINES = ("random", "random-frame")
"""The baselines that take ``?seed=N``."""
FITTED_BASELINES = ("constant", "history", "history-masked")
"""The baselines fitted on a train dataset (``?fit=DIR``)."""
BASELINES = PLAIN_BASELINES + SEEDED_BASELINES + FITTED_BASELINES
"""Every ``baseline:<name>`` (`owmm_logs.vlm.baseline`)."""
GROUNDER_KINDS = ("robopoint", "pivot")
"""The affordance grounders of a modular model (`owmm_logs.vlm.grounders`)."""

_BASELINE_FORM_LIST = ("baseline:center", "baseline:random[?seed=N]", "baseline:random-frame[?seed=N]",
                       "baseline:blob", "baseline:colour-word", "baseline:constant?fit=DIR",
                       "baseline:history?fit=DIR", "baseline:history-masked?fit=DIR")
_BASELINE_FORMS = ", ".join(_BASELINE_FORM_LIST[:-1]) + " or " + _BASELINE_FORM_LIST[-1]
SPEC_FORMS = ", ".join(("oracle", *_BASELINE_FORM_LIST, "openai:<base-url>[#<model>]", "hf:<path>",
                        "cassette:<dir>[?mode=…&model=<spec>]",
                        "modular:planner=<spec>,grounder=robopoint:<spec>|pivot:<spec>"))


@dataclass(frozen=True)
class ModelSpec:
    """A parsed spec.

    `target` is the base URL (openai), the checkpoint path (hf), the cassette
    directory (cassette), the baseline's name (baseline) or "" (oracle). `model` is the served model name for openai
    (None: ask the server). `options` holds cassette options as strings.
    """
    kind: Kind
    target: str = ""
    model: str | None = None
    options: Mapping[str, str] = field(default_factory=lambda: MappingProxyType({}))


def _short(text: str, limit: int = 80) -> str:
    """The spec as shown in an error: one line, bounded length."""
    one = text.replace("\r", " ").replace("\n", " ")
    return repr(one if len(one) <= limit else one[:limit] + "…")


def _fail(spec: str, problem: str) -> ModelSpecError:
    return ModelSpecError(f"bad model spec {_short(spec)}: {problem}")


def parse_spec(spec: str) -> ModelSpec:
    """Parse a spec string, or raise `ModelSpecError` saying what is wrong."""
    if not isinstance(spec, str):
        raise ModelSpecError(f"model spec must be a string, not {type(spec).__name__}")
    s = spec.strip()
    if not s:
        raise ModelSpecError(f"empty model spec: expected one of {SPEC_FORMS}")
    if "\n" in s or "\r" in s:
        raise _fail(spec, "a spec is one line")
    head, sep, rest = s.partition(":")
    kind = head.lower()
    if kind == "oracle":
        if sep:
            raise _fail(spec, "'oracle' takes no argument")
        return ModelSpec("oracle")
    if not sep:
        raise _fail(spec, f"unknown kind {head!r}; expected one of {SPEC_FORMS}")
    if kind == "baseline":
        return _parse_baseline(spec, rest)
    if kind == "openai":
        return _parse_openai(spec, rest)
    if kind == "hf":
        if not rest.strip():
            raise _fail(spec, "hf needs a checkpoint path: hf:<path>")
        return ModelSpec("hf", target=rest.strip())
    if kind == "cassette":
        return _parse_cassette(spec, rest)
    if kind == "modular":
        return _parse_modular(spec, rest)
    raise _fail(spec, f"unknown kind {head!r}; expected one of {SPEC_FORMS}")


def _parse_baseline(spec: str, rest: str) -> ModelSpec:
    name, qsep, query = rest.strip().partition("?")
    if name in PLAIN_BASELINES:
        if qsep:
            raise _fail(spec, f"baseline:{name} takes no options")
        return ModelSpec("baseline", target=name)
    if name in FITTED_BASELINES:
        if not query.startswith("fit=") or not query[len("fit="):].strip():
            raise _fail(spec, f"baseline:{name} needs its train dataset: baseline:{name}?fit=DIR")
        return ModelSpec("baseline", target=name, options=MappingProxyType({"fit": query[len("fit="):].strip()}))
    if name not in SEEDED_BASELINES:
        raise _fail(spec, f"unknown baseline; expected {_BASELINE_FORMS}")
    options: dict[str, str] = {}
    for item in query.split("&") if qsep else ():
        key, eq, value = item.partition("=")
        if key != "seed" or not eq:
            raise _fail(spec, f"baseline:{name} takes only seed=<int>, not {item!r}")
        if key in options:
            raise _fail(spec, "seed given twice")
        if not value.isdigit():
            raise _fail(spec, f"seed must be a non-negative integer, not {value!r}")
        options[key] = value
    return ModelSpec("baseline", target=name, options=MappingProxyType(options))


def _parse_openai(spec: str, rest: str) -> ModelSpec:
    url, hsep, model = rest.partition("#")
    url = url.strip()
    if not url:
        raise _fail(spec, "openai needs a base URL: openai:<base-url>[#<model>]")
    parts = urlsplit(url)
    if parts.scheme not in ("http", "https") or not parts.hostname:
        raise _fail(spec, "the base URL must be http(s)://host[:port][/path], e.g. http://127.0.0.1:23333/v1")
    if parts.username is not None or parts.password is not None:
        # Never echo the URL here: it holds a credential.
        raise ModelSpecError("bad model spec: the base URL carries credentials; "
                             "put the API key in an environment variable (OPENAI_API_KEY) instead")
    if parts.query or parts.fragment:
        raise _fail(spec, "the base URL takes no query string")
    try:
        _ = parts.port                # urllib parses the port only when asked
    except ValueError:
        raise _fail(spec, "the base URL has a bad port") from None
    if hsep and not model.strip():
        raise _fail(spec, "empty model name after '#'")
    return ModelSpec("openai", target=url.rstrip("/"), model=model.strip() if hsep else None)


def _parse_cassette(spec: str, rest: str) -> ModelSpec:
    directory, qsep, query = rest.partition("?")
    directory = directory.strip()
    if not directory:
        raise _fail(spec, "cassette needs a directory: cassette:<dir>")
    options: dict[str, str] = {}
    remaining = query if qsep else ""
    while remaining:
        if remaining.startswith("model="):
            options["model"] = remaining[len("model="):]   # verbatim to the end
            break
        item, _, remaining = remaining.partition("&")
        key, eq, value = item.partition("=")
        if not eq or not key:
            raise _fail(spec, f"cassette option {item!r} is not key=value")
        if key not in CASSETTE_OPTIONS:
            raise _fail(spec, f"unknown cassette option {key!r} (known: {', '.join(CASSETTE_OPTIONS)})")
        if key in options:
            raise _fail(spec, f"cassette option {key!r} given twice")
        options[key] = value
    if "model" in options:
        if not options["model"].strip():
            raise _fail(spec, "empty inner model after 'model='")
        inner = parse_spec(options["model"])   # validate now; one-line error either way
        if inner.kind == "cassette":
            raise _fail(spec, "a cassette cannot wrap another cassette")
    if "mode" in options and options["mode"] not in CASSETTE_MODES:
        raise _fail(spec, f"cassette mode {options['mode']!r} is not one of {', '.join(CASSETTE_MODES)}")
    return ModelSpec("cassette", target=directory, options=MappingProxyType(options))


def _parse_modular(spec: str, rest: str) -> ModelSpec:
    body = rest.strip()
    if not body.startswith("planner="):
        raise _fail(spec, "modular needs planner=<spec>,grounder=robopoint:<spec>|pivot:<spec>")
    planner, sep, grounder = body[len("planner="):].partition(",grounder=")
    if not sep or not planner.strip() or not grounder.strip():
        raise _fail(spec, "modular needs planner=<spec>,grounder=robopoint:<spec>|pivot:<spec>")
    gkind, gsep, gspec = grounder.partition(":")
    if gkind not in GROUNDER_KINDS or not gsep or not gspec.strip():
        raise _fail(spec, f"the grounder must be robopoint:<spec> or pivot:<spec>, not {grounder[:40]!r}")
    for inner in (planner, gspec):
        if parse_spec(inner).kind == "modular":
            raise _fail(spec, "a modular model cannot hold another modular model")
    return ModelSpec("modular", target="", options=MappingProxyType(
        {"planner": planner.strip(), "grounder": gkind, "grounder_model": gspec.strip()}))
