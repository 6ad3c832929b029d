"""Model backends behind one `Model` interface, named by one spec string.

    load_model("oracle")
    load_model("baseline:center")                                     # the trivial floors
    load_model("baseline:random?seed=3")
    load_model("baseline:constant?fit=out/sft_train")                 # fitted on a train set
    load_model("openai:http://127.0.0.1:23333/v1#owmm-vlm", max_inflight=8)
    load_model("hf:checkpoints/owmm-vlm", max_new_tokens=512)
    load_model("cassette:cas/run1")                                   # replay only
    load_model("cassette:cas/run1?mode=record-new&model=openai:http://127.0.0.1:23333/v1")
    load_model("cassette:cas/run1", mode="record-new", model="openai:http://…")   # same
    load_model("modular:planner=openai:http://…#gpt-4o,grounder=robopoint:openai:http://…#robopoint")

Keyword options by kind (anything else is a `ModelSpecError`):

* every kind — `box_format` (``xyxy`` | ``xywh`` | None): the box convention its answers
  are parsed in; the loaded model carries it as its ``box_format`` attribute
  (`base.model_box_format`; None, the default, means the input's convention). The oracle,
  the baselines and a modular model write their boxes in it.
* oracle, baseline — nothing else.
* openai — `model` (served name; overrides ``#<model>``), `api_key_env`, `seed`,
  `max_tokens`, `layout`, `connect_timeout_s`, `read_timeout_s`, `total_timeout_s`,
  `max_response_bytes`, `retries`, `backoff_s`, `max_backoff_s`, `max_retry_after_s`,
  `max_inflight` (see `OpenAIModel`).
* modular — nothing else (its planner and grounder are loaded from their own specs).

Options are typed and checked by `options.check_options` (``--model-option`` strings by
`parse_model_options`): a wrong type or value is a one-line `ModelSpecError`.
* hf — `max_new_tokens`, `device`, `dtype`, `name` (see `HFModel`).
* cassette — `box_format`, `mode` (``replay`` | ``record-new`` | ``record-all``) and `model`: the inner
  model as a spec string or a `Model` object; options given in the spec string and
  as keywords must not disagree. Any other keyword is passed on to the inner model
  when it is loaded from a spec string (e.g. `max_inflight`).

Backends are imported when loaded, so `hf` costs nothing unless used.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from owmm_logs.errors import ModelSpecError
from owmm_logs.vlm.base import Model, ModelAnswer, ModelRequest, model_box_format
from owmm_logs.vlm.options import (
    BOX_FORMAT,
    answering_options,
    check_options,
    parse_option_items,
    recorded_options,
)
from owmm_logs.vlm.spec import CassetteMode, ModelSpec, parse_spec

__all__ = ["Model", "ModelAnswer", "ModelRequest", "ModelSpec", "answering_options", "load_model",
           "model_box_format", "options_kind", "parse_model_options", "parse_spec", "recorded_model_options"]

def options_kind(spec: str) -> str:
    """The backend kind whose options a spec takes: a recording cassette's inner model's."""
    parsed = parse_spec(spec)
    if parsed.kind == "cassette":
        inner = parsed.options.get("model")
        return parse_spec(inner).kind if inner is not None else "cassette"
    return parsed.kind


def parse_model_options(spec: str, items: list[str]) -> dict[str, Any]:
    """``--model-option KEY=VALUE`` items as the typed options of the backend `spec` names;
    a bad key or value is one `ModelSpecError`, before anything is opened."""
    kind = options_kind(spec)
    if kind == "cassette":
        other = [i for i in items if i.partition("=")[0].strip() != BOX_FORMAT.name]
        if other:
            raise ModelSpecError(f"a replay-only cassette takes no --model-option but {BOX_FORMAT.name} "
                                 "(options go to the inner model of mode=record-new or record-all)")
    return parse_option_items(kind, items)


def recorded_model_options(spec: str, options: dict[str, Any]) -> dict[str, Any]:
    """The backend options of the model `spec` names, as an episode log records them
    (canonical, no secrets: see `options.recorded_options`)."""
    return recorded_options(options_kind(spec), options)


def load_model(spec: str, **options: Any) -> Model:
    """Open the model a spec string names; see the module docstring for options."""
    box_format = BOX_FORMAT.check(options.pop(BOX_FORMAT.name, None), f"{parse_spec(spec).kind} model")
    model = _load(spec, options)
    try:
        setattr(model, BOX_FORMAT.name, box_format)
    except AttributeError:      # a backend that cannot take it (none of ours): the input's convention
        if box_format is not None:
            model.close()
            raise ModelSpecError(f"{spec}: this model cannot take option box_format") from None
    return model


def _load(spec: str, options: dict[str, Any]) -> Model:
    parsed = parse_spec(spec)
    if parsed.kind == "oracle":
        check_options("oracle", options)
        from owmm_logs.vlm.oracle import OracleModel
        return OracleModel()
    if parsed.kind == "baseline":
        check_options("baseline", options)
        return _load_baseline(parsed)
    if parsed.kind == "openai":
        options = check_options("openai", options)
        from owmm_logs.vlm.openai_compat import OpenAIModel
        model = options.pop("model", None) or parsed.model
        return OpenAIModel(parsed.target, model, **options)
    if parsed.kind == "modular":
        return _load_modular(parsed, options)
    if parsed.kind == "hf":
        options = check_options("hf", options)
        from owmm_logs.vlm.hf import HFModel
        return HFModel(parsed.target, **options)
    return _load_cassette(parsed, options)


def _baseline_makers() -> tuple[dict[str, Callable[[], Model]], dict[str, Callable[[int], Model]],
                               dict[str, Callable[[str], Model]]]:
    """The class of each baseline name (`spec.PLAIN_BASELINES`, `SEEDED_BASELINES` and
    `FITTED_BASELINES`): made of nothing, of a seed, of a train dataset."""
    from owmm_logs.vlm import baseline as b
    from owmm_logs.vlm.boxes import RandomBaselineInFormat
    plain: dict[str, Callable[[], Model]] = {
        "center": b.CenterBaseline, "blob": b.BlobBaseline, "colour-word": b.ColourWordBaseline}
    seeded: dict[str, Callable[[int], Model]] = {
        "random": RandomBaselineInFormat, "random-frame": b.RandomFrameBaseline}
    fitted: dict[str, Callable[[str], Model]] = {
        "constant": b.ConstantBaseline, "history": b.HistoryBaseline, "history-masked": b.MaskedHistoryBaseline}
    return plain, seeded, fitted


def _load_baseline(parsed: ModelSpec) -> Model:
    plain, seeded, fitted = _baseline_makers()
    if parsed.target in fitted:
        return fitted[parsed.target](parsed.options["fit"])
    if parsed.target in seeded:
        return seeded[parsed.target](int(parsed.options.get("seed", "0")))
    return plain[parsed.target]()


def _load_modular(parsed: ModelSpec, options: dict[str, Any]) -> Model:
    """A planner and a grounder; options go to neither (give them in each inner spec's
    own run, or record each into a cassette)."""
    check_options("modular", options)
    from owmm_logs.vlm.modular import ModularModel
    planner = load_model(parsed.options["planner"])
    try:
        grounder = load_model(parsed.options["grounder_model"])
    except BaseException:
        planner.close()
        raise
    return ModularModel(planner, parsed.options["grounder"], grounder)


def _recorded_served_name(directory: str, inner_spec: str) -> str | None:
    """The served name a cassette recorded from the server an ``openai:URL`` spec (no
    ``#MODEL``) names, read from its manifest: so that record-new asks that server
    nothing until an answer is missing — every recorded answer replays with it down.
    None when the spec names its model, or the cassette holds another server's answers
    (then the server is asked, and the manifest check says what differs)."""
    from urllib.parse import urlsplit

    from owmm_logs.vlm.cassette import read_manifest
    inner = parse_spec(inner_spec)
    if inner.kind != "openai" or inner.model is not None:
        return None
    manifest = read_manifest(directory)
    model = manifest.get("model") if manifest is not None else None
    if not isinstance(model, str) or not model.startswith("openai:"):
        return None
    name, at, host = model[len("openai:"):].rpartition("@")
    return name if at and name and host == urlsplit(inner.target).netloc.lower() else None


def _load_cassette(parsed: ModelSpec, options: dict[str, Any]) -> Model:
    """A cassette: its mode, then its inner model (none for a replay), from the spec and
    the keyword options together; options left over go to an inner model loaded from a
    spec string."""
    from owmm_logs.vlm.cassette import CassetteModel, check_inner
    mode = _cassette_mode(parsed.options.get("mode"), options.pop("mode", None))
    given = _inner_given(parsed.options.get("model"), options.pop("model", None))
    check_inner(mode, given is not None,
                needs_one=f"(cassette:<dir>?mode={mode}&model=<spec>, or model=…)")
    if given is None:
        if options:
            raise ModelSpecError(f"cassette: unknown options {', '.join(sorted(options))} for mode=replay")
        return CassetteModel(parsed.target, mode="replay")
    inner = _cassette_inner(parsed.target, mode, given, options)
    try:
        return CassetteModel(parsed.target, mode=mode, inner=inner)
    except BaseException:
        inner.close()
        raise


def _cassette_mode(in_spec: str | None, as_option: object) -> CassetteMode:
    """The mode the spec (``?mode=``) and the ``mode`` option give, which must agree;
    ``replay`` when neither does."""
    from owmm_logs.vlm.cassette import checked_mode
    if as_option is not None and in_spec is not None and as_option != in_spec:
        raise ModelSpecError(f"cassette: mode {as_option!r} given as an option but {in_spec!r} in the spec")
    return checked_mode(as_option or in_spec or "replay")


def _inner_given(in_spec: str | None, as_option: object) -> object:
    """The inner model the spec (``&model=``) or the ``model`` option gives (a spec string,
    or whatever object the option holds), not both; None when neither does."""
    if as_option is not None and in_spec is not None:
        raise ModelSpecError("cassette: inner model given both in the spec (model=…) and as an option")
    return as_option if as_option is not None else in_spec


def _cassette_inner(directory: str, mode: CassetteMode, given: object, options: dict[str, Any]) -> Model:
    """The model a recording cassette asks: loaded from a spec string with `options`, or
    the `Model` object given (which takes no options)."""
    if isinstance(given, str):
        if parse_spec(given).kind == "cassette":
            raise ModelSpecError("cassette: a cassette cannot wrap another cassette")
        if mode == "record-new" and "model" not in options:
            recorded = _recorded_served_name(directory, given)
            if recorded is not None:
                options = {**options, "model": recorded}
        return load_model(given, **options)
    if options:
        raise ModelSpecError(f"cassette: options {', '.join(sorted(options))} cannot be passed "
                             "to an inner model given as an object")
    if not isinstance(given, Model):
        raise ModelSpecError(f"cassette: model= must be a spec string or a Model, "
                             f"not {type(given).__name__}")
    return given
