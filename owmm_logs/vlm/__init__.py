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

from typing import Any

from owmm_logs.errors import ModelSpecError
from owmm_logs.vlm.base import Model, ModelAnswer, ModelRequest, model_box_format
from owmm_logs.vlm.options import (BOX_FORMAT, answering_options, check_options, parse_option_items,
                                   recorded_options)
from owmm_logs.vlm.spec import CASSETTE_MODES, ModelSpec, parse_spec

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
        from owmm_logs.vlm import baseline as b
        if parsed.target == "center":
            return b.CenterBaseline()
        if parsed.target == "blob":
            return b.BlobBaseline()
        if parsed.target == "colour-word":
            return b.ColourWordBaseline()
        if parsed.target == "constant":
            return b.ConstantBaseline(parsed.options["fit"])
        if parsed.target == "history":
            return b.HistoryBaseline(parsed.options["fit"])
        if parsed.target == "history-masked":
            return b.MaskedHistoryBaseline(parsed.options["fit"])
        if parsed.target == "random-frame":
            return b.RandomFrameBaseline(int(parsed.options.get("seed", "0")))
        from owmm_logs.vlm.boxes import RandomBaselineInFormat
        return RandomBaselineInFormat(int(parsed.options.get("seed", "0")))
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
    from owmm_logs.vlm.cassette import CassetteModel
    mode = parsed.options.get("mode")
    kw_mode = options.pop("mode", None)
    if kw_mode is not None and mode is not None and kw_mode != mode:
        raise ModelSpecError(f"cassette: mode {kw_mode!r} given as an option but {mode!r} in the spec")
    mode = kw_mode or mode or "replay"
    if mode not in CASSETTE_MODES:
        raise ModelSpecError(f"cassette: mode {mode!r} is not one of {', '.join(CASSETTE_MODES)}")
    inner_spec = parsed.options.get("model")
    kw_inner = options.pop("model", None)
    if kw_inner is not None and inner_spec is not None:
        raise ModelSpecError("cassette: inner model given both in the spec (model=…) and as an option")
    if mode == "replay":
        if inner_spec is not None or kw_inner is not None:
            raise ModelSpecError("cassette: mode=replay takes no inner model "
                                 "(use mode=record-new or record-all to record)")
        if options:
            raise ModelSpecError(f"cassette: unknown options {', '.join(sorted(options))} for mode=replay")
        return CassetteModel(parsed.target, mode="replay")
    inner: Model | None
    if kw_inner is None and inner_spec is None:
        raise ModelSpecError(f"cassette: mode={mode} needs an inner model "
                             f"(cassette:<dir>?mode={mode}&model=<spec>, or model=…)")
    if isinstance(kw_inner, str) or inner_spec is not None:
        text = kw_inner if isinstance(kw_inner, str) else inner_spec
        assert text is not None
        if parse_spec(text).kind == "cassette":
            raise ModelSpecError("cassette: a cassette cannot wrap another cassette")
        if mode == "record-new" and "model" not in options:
            recorded = _recorded_served_name(parsed.target, text)
            if recorded is not None:
                options = {**options, "model": recorded}
        inner = load_model(text, **options)
    else:
        if options:
            raise ModelSpecError(f"cassette: options {', '.join(sorted(options))} cannot be passed "
                                 "to an inner model given as an object")
        if not isinstance(kw_inner, Model):
            raise ModelSpecError(f"cassette: model= must be a spec string or a Model, "
                                 f"not {type(kw_inner).__name__}")
        inner = kw_inner
    try:
        return CassetteModel(parsed.target, mode=mode, inner=inner)
    except BaseException:
        inner.close()
        raise
