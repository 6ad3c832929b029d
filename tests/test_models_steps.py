"""The named steps of the model backends and the agent contract, and their single sources
of truth: option checking (`vlm.options.Option`), request drift (`agent.records`), the
cassette's mode and inner-model rules (`vlm.cassette`), the baseline and grounder names
(`vlm.spec`), and the transformers releases `vlm.hf.without_video` is proven on."""

from __future__ import annotations

import dataclasses
import importlib.util
import math
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import pytest

from owmm_logs import contract
from owmm_logs.agent import PromptImage, build_prompt, request_record, task_instruction
from owmm_logs.agent.records import _drifted_images, _template_drifted, _texts
from owmm_logs.errors import ModelSpecError
from owmm_logs.vlm import _baseline_makers, hf, load_model, parse_spec
from owmm_logs.vlm.cassette import CassetteModel, check_inner, checked_mode
from owmm_logs.vlm.modular import ModularModel
from owmm_logs.vlm.options import Option
from owmm_logs.vlm.oracle import OracleModel
from owmm_logs.vlm.spec import (
    BASELINES,
    CASSETTE_MODES,
    FITTED_BASELINES,
    GROUNDER_KINDS,
    PLAIN_BASELINES,
    SEEDED_BASELINES,
)

# --- options ---------------------------------------------------------------------


def test_an_int_option_takes_integral_floats_as_ints_and_refuses_the_rest() -> None:
    opt = Option("n", int, "a count", minimum=1)
    assert opt._as_int(3.0, "w") == 3 and isinstance(opt._as_int(3.0, "w"), int)
    assert opt._as_int(7, "w") == 7
    for bad in (1.5, True, "3", math.nan):
        with pytest.raises(ModelSpecError, match="option n must be an integer ≥ 1"):
            opt._as_int(bad, "w")


def test_a_float_option_is_finite_and_never_a_bool() -> None:
    opt = Option("s", float, "seconds", positive=True)
    assert opt._as_float(2, "w") == 2.0 and isinstance(opt._as_float(2, "w"), float)
    for bad in (math.inf, math.nan, False, "1.0"):
        with pytest.raises(ModelSpecError, match="option s must be a number > 0"):
            opt._as_float(bad, "w")


def test_bounds_are_strict_for_positive_and_inclusive_for_minimum() -> None:
    positive = Option("p", float, "", positive=True)
    assert not positive._in_bounds(0.0) and positive._in_bounds(1e-9)
    floor = Option("m", int, "", minimum=2)
    assert not floor._in_bounds(1) and floor._in_bounds(2)
    assert Option("any", float, "")._in_bounds(-5.0)


def test_a_bound_error_shows_the_converted_value() -> None:
    with pytest.raises(ModelSpecError, match=r"where: option n must be an integer ≥ 1, not 0$"):
        Option("n", int, "", minimum=1).check(0.0, "where")
    with pytest.raises(ModelSpecError, match=r"not 0\.0$"):
        Option("s", float, "", positive=True).check(0, "where")


def test_a_string_option_is_not_blank_and_one_of_its_choices() -> None:
    opt = Option("layout", str, "", choices=("a", "b"))
    assert opt._as_str("a", "w") == "a"
    for bad in ("c", " ", 3):
        with pytest.raises(ModelSpecError, match="must be one of a, b"):
            opt._as_str(bad, "w")
    assert Option("name", str, "")._as_str("anything", "w") == "anything"


# --- request drift -------------------------------------------------------------------

TASK = task_instruction("the cracker box", "kitchen counter", "dining table")


def _images(tag: int = 0) -> list[PromptImage]:
    return [PromptImage(b"\x89PNG" + bytes([i + tag]) * 12, "png", "scene" if i < 9 else "ego", i,
                        contract.SCENE_IMAGES if i < 9 else contract.RGB, 1000 + i) for i in range(1, 10)]


def _record(history: str = "h") -> dict[str, Any]:
    imgs = _images()
    return request_record(build_prompt(TASK, imgs[:-1], imgs[-1], history), 1, "m", {})


def test_texts_are_the_logged_text_items_or_none_for_other_parts() -> None:
    assert _texts([{"type": "text", "text": "a"}, {"type": "image", "image": 0}, {"type": "text"}]) == ["a", None]
    assert _texts("not a list") is None
    assert _texts([{"type": "video"}]) is None


def test_the_template_drifts_with_the_version_or_the_text_not_the_history() -> None:
    rec = _record("h")
    imgs = _images()
    rebuilt = build_prompt(TASK, imgs[:-1], imgs[-1], "another history")
    assert not _template_drifted(rec, rebuilt)          # the history differs, the template does not
    assert _template_drifted(dict(rec, prompt_version="owmm-vlm/0"), rebuilt)
    parts = [dict(p) for p in rec["parts"]]
    parts[0]["text"] = parts[0]["text"] + " (edited)"
    assert _template_drifted(dict(rec, parts=parts), rebuilt)
    assert _template_drifted(dict(rec, parts="garbage"), rebuilt)


def test_drifted_images_are_labelled_by_index_in_order() -> None:
    rec = _record()
    imgs = _images()
    imgs[2] = dataclasses.replace(imgs[2], data=b"re-encoded")
    imgs[8] = dataclasses.replace(imgs[8], data=b"another view")
    assert _drifted_images(rec, build_prompt(TASK, imgs[:-1], imgs[-1], "h")) == [3, 9]
    same = _images()
    rebuilt = build_prompt(TASK, same[:-1], same[-1], "h")
    assert _drifted_images(rec, rebuilt) == []
    # an image the log lacks, or a logged entry that is not a mapping, has drifted
    assert _drifted_images(dict(rec, images=rec["images"][:7]), rebuilt) == [8, 9]
    assert _drifted_images(dict(rec, images=["x", *rec["images"][1:]]), rebuilt) == [1]
    # an image the rebuilt prompt lacks is named by its logged index
    extra = dict(rec["images"][0], index=10)
    assert _drifted_images(dict(rec, images=[*rec["images"], extra]), rebuilt) == [10]


# --- cassette rules ------------------------------------------------------------------


def test_checked_mode_accepts_exactly_the_cassette_modes() -> None:
    assert [checked_mode(m) for m in CASSETTE_MODES] == list(CASSETTE_MODES)
    for bad in ("fast", "", None, "Replay"):
        with pytest.raises(ModelSpecError, match="is not one of replay, record-new, record-all"):
            checked_mode(bad)


def test_replay_takes_no_inner_model_and_recording_needs_one() -> None:
    check_inner("replay", False, needs_one="x")
    check_inner("record-new", True, needs_one="x")
    with pytest.raises(ModelSpecError, match=r"^cassette: mode=replay takes no inner model"):
        check_inner("replay", True, needs_one="x")
    with pytest.raises(ModelSpecError, match=r"^cassette: mode=record-all needs an inner model \(from here\)$"):
        check_inner("record-all", False, needs_one="(from here)")


def test_every_cassette_mode_opens_a_cassette(tmp_path: Path) -> None:
    CassetteModel(tmp_path, mode="record-new", inner=OracleModel()).close()
    for mode in CASSETTE_MODES:
        inner = None if mode == "replay" else OracleModel()
        cas = CassetteModel(tmp_path, mode=mode, inner=inner)
        assert cas.mode == mode
        cas.close()


# --- names ---------------------------------------------------------------------------


def test_every_baseline_name_parses_and_has_one_maker_of_its_kind() -> None:
    plain, seeded, fitted = _baseline_makers()
    assert (tuple(plain), tuple(seeded), tuple(fitted)) == (PLAIN_BASELINES, SEEDED_BASELINES, FITTED_BASELINES)
    assert sorted(BASELINES) == sorted({*plain, *seeded, *fitted})
    for name in BASELINES:
        query = "?fit=DIR" if name in FITTED_BASELINES else ""
        assert parse_spec(f"baseline:{name}{query}").target == name
    for name in (*PLAIN_BASELINES, *SEEDED_BASELINES):
        assert load_model(f"baseline:{name}").model_id.startswith(f"baseline:{name}")


def test_a_modular_model_takes_exactly_the_spec_grounder_kinds() -> None:
    for kind in GROUNDER_KINDS:
        assert ModularModel(OracleModel(), kind, OracleModel()).kind == kind
        assert parse_spec(f"modular:planner=oracle,grounder={kind}:oracle").options["grounder"] == kind
    with pytest.raises(ValueError, match="unknown grounder"):
        ModularModel(OracleModel(), "owl", OracleModel())


# --- the no-video processor's pin --------------------------------------------------


class _WithVideo:
    def __init__(self, image_processor: Any = None, tokenizer: Any = None, video_processor: Any = None,
                 image_seq_length: int = 256, chat_template: Any = None, **kwargs: Any) -> None:
        self.parts = (image_processor, tokenizer, video_processor, image_seq_length, chat_template)


class _WithoutVideo:
    def __init__(self, image_processor: Any = None, tokenizer: Any = None) -> None:
        self.parts = (image_processor, tokenizer)


def test_proven_releases_pass_and_others_say_what_to_do_in_one_line() -> None:
    for proven in hf.VIDEOLESS_PROVEN_ON:
        hf.check_videoless_proven(f"{proven}.0")
        hf.check_videoless_proven(f"{proven}.3.dev0")
    for other in ("4.57.1", "5.99.0", "6.0.0", "5"):
        with pytest.raises(ModelSpecError) as err:
            hf.check_videoless_proven(other)
        assert "\n" not in str(err.value) and other in str(err.value) and "torchvision" in str(err.value)


def _fake_transformers(monkeypatch: pytest.MonkeyPatch, version: str) -> None:
    monkeypatch.setattr(hf, "_require", lambda module: SimpleNamespace(__version__=version))


def test_without_video_drops_the_video_part_on_a_proven_release(monkeypatch: pytest.MonkeyPatch) -> None:
    import inspect
    _fake_transformers(monkeypatch, f"{hf.VIDEOLESS_PROVEN_ON[0]}.1")
    cls = hf.without_video(_WithVideo)
    assert "video_processor" not in inspect.signature(cls.__init__).parameters
    assert "image_seq_length" in inspect.signature(cls.__init__).parameters     # its settings stay
    built: Any = cls(image_processor="ip", tokenizer="tk", image_seq_length=1)
    assert built.parts == ("ip", "tk", None, 1, None) and isinstance(built, _WithVideo)


def test_without_video_refuses_an_unproven_release_and_passes_other_classes(
        monkeypatch: pytest.MonkeyPatch) -> None:
    _fake_transformers(monkeypatch, "9.0.0")
    with pytest.raises(ModelSpecError, match="not 9.0.0"):
        hf.without_video(_WithVideo)
    assert hf.without_video(_WithoutVideo) is _WithoutVideo      # nothing to rewrite: no pin


def test_the_pin_error_is_not_buried_in_the_loader_message(monkeypatch: pytest.MonkeyPatch,
                                                             tmp_path: Path) -> None:
    def auto_fails(path: str) -> None:
        raise OSError("needs torchvision")

    def pieces_unproven(path: str) -> None:
        hf.check_videoless_proven("9.0.0")

    monkeypatch.setattr(hf, "_require", lambda module: SimpleNamespace(
        AutoProcessor=SimpleNamespace(from_pretrained=auto_fails)))
    monkeypatch.setattr(hf, "_processor_from_pieces", pieces_unproven)
    with pytest.raises(ModelSpecError, match=r"^hf: this processor needs torchvision"):
        hf._load_processor(str(tmp_path))


@pytest.mark.skipif(importlib.util.find_spec("transformers") is None, reason="the hf extra is not installed")
def test_the_installed_transformers_reads_a_no_video_processors_parts_from_its_signature() -> None:
    # the mechanism without_video relies on, on the release installed here
    import transformers
    hf.check_videoless_proven(transformers.__version__)
    cls: Any = hf.without_video(transformers.InternVLProcessor)
    assert cls.get_attributes() == ["image_processor", "tokenizer"]
