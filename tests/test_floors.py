"""The floors a blind agent sets: the train-set fit, the floor backends, `--floor-fit`, and
the in-sample floors of stats.json."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest

from owmm_logs.agent.parse import parse_action
from owmm_logs.agent.types import GroundTruth
from owmm_logs.errors import ModelError, ModelSpecError
from owmm_logs.metrics import DIAG, score_step
from owmm_logs.vlm import load_model, parse_spec
from owmm_logs.vlm.base import ModelRequest
from owmm_logs.vlm.baseline import CENTER_BOX, blob_box
from owmm_logs.vlm.floor_fit import (
    constant_point,
    fit_floors,
    history_table,
    load_fit,
    majority,
)
from tests.chat_server import make_prompt
from tests.conftest import run_owmm


def write_dataset(root: Path, samples: list[tuple[dict, str]]) -> Path:
    """A hand-made dataset folder: meta.json and samples.jsonl (what the fit reads)."""
    root.mkdir(parents=True)
    (root / "meta.json").write_text("{}")
    (root / "samples.jsonl").write_text("".join(
        json.dumps({"schema": "owmm.sft_sample/1", "ground_truth": gt, "request": {"history": h}}) + "\n"
        for gt, h in samples))
    return root


def box(cx: float, cy: float, half: float = 10) -> list[float]:
    return [cx - half, cy - half, cx + half, cy + half]


def _truth(record: dict[str, Any]) -> GroundTruth:
    """The ground truth a hand-made label record describes."""
    gt = GroundTruth.from_json(record)
    assert gt is not None
    return gt


#: Hand-made labels and the histories they follow.
HAND: list[tuple[dict[str, Any], str]] = [
        ({"action": "search_scene_frame", "frame": 3}, ""),
        ({"action": "search_scene_frame", "frame": 5}, ""),
        ({"action": "nav_to_point", "box": box(200, 200)}, ""),
        ({"action": "search_scene_frame", "frame": 3}, "after pick"),
        ({"action": "nav_to_point", "box": box(200, 400)}, "after search"),
        ({"action": "nav_to_point", "box": box(400, 200)}, "after search"),
        ({"action": "nav_to_point", "box": box(400, 400)}, "after search"),
        ({"action": "pick", "box": box(100, 500)}, "after nav"),
        ({"action": "pick", "box": box(300, 500)}, "after nav"),
        ({"action": "pick", "box": box(800, 500)}, "after nav"),
        ({"action": "place", "box": [0, 0, 20, 20]}, "after nav"),
        ({"action": "place", "box": box(400, 400)}, "after nav")]


# --- the fit, by hand ---------------------------------------------------------------------
def test_constant_point_is_the_geometric_median() -> None:
    assert constant_point([(200, 200), (200, 400), (400, 200), (400, 400)]) == (300, 300)   # a square's centre
    assert constant_point([(100, 500), (300, 500), (800, 500)]) == (300, 500)               # collinear: the middle
    assert constant_point([(100, 100), (100, 100), (900, 900)]) == (100, 100)               # not the mean (367)
    assert constant_point([]) == (500, 500)
    assert constant_point([(0, 0)]) == (10, 10)          # kept inside so its 20-unit box is
    # no point of a coarse grid does better (the fit maximises the mean paper score)
    rng = np.random.default_rng(3)
    pts = [tuple(p) for p in rng.uniform(0, 1000, (60, 2)) * [1.0, 0.4] + [0, 500]]
    best = constant_point(pts)
    def mean_d(p: tuple[float, float]) -> float:
        return sum(math.hypot(p[0] - x, p[1] - y) for x, y in pts) / len(pts)
    grid = min(mean_d((x, y)) for x in range(0, 1001, 10) for y in range(0, 1001, 10))
    assert mean_d(best) <= grid + 1e-9


def test_history_table_is_the_most_frequent_action_per_exact_history() -> None:
    table, default, counts = history_table([("", "search_scene_frame"), ("", "search_scene_frame"),
                                            ("", "nav_to_point"), ("a", "place"), ("a", "pick"),
                                            ("b", "nav_to_point"), ("b ", "pick")])
    # ties go in ACTIONS order (search, nav, pick, place); "b " is not "b"
    assert table == {"": "search_scene_frame", "a": "pick", "b": "nav_to_point", "b ": "pick"}
    assert default == "search_scene_frame"          # search 2, nav 2: the tie goes to search
    assert counts["a"] == {"place": 1, "pick": 1}
    assert majority({}) == "search_scene_frame"


def test_fit_of_hand_made_labels_and_its_dataset_reader(tmp_path: Path) -> None:
    fit = fit_floors([(_truth(gt), h) for gt, h in HAND])
    # place: two labels, every point between them is as good; the iteration stays at their mean
    assert fit.points == {"nav_to_point": (300, 300), "pick": (300, 500), "place": (205, 205)}
    assert fit.frame == 3 and fit.samples == 12
    assert fit.actions == {"": "search_scene_frame", "after pick": "search_scene_frame",
                           "after search": "nav_to_point", "after nav": "pick"}
    assert fit.default_action == "nav_to_point"     # nav 4, pick 3, search 3, place 2
    assert fit.action_for("never seen") == "nav_to_point"
    assert fit.box("pick") == (290.0, 490.0, 310.0, 510.0)
    read = load_fit(write_dataset(tmp_path / "ds", HAND))
    assert (read.points, read.frame, read.actions, read.samples) == (fit.points, fit.frame, fit.actions, 12)
    assert read.dataset == str(tmp_path / "ds") and len(read.digest) == 64
    assert read.summary()["points"]["pick"] == [300, 500]


@pytest.mark.parametrize("make,words", [
    (lambda root: root, "no such dataset folder"),
    (lambda root: (root.mkdir(), root)[1], "samples.jsonl: no such file"),
    (lambda root: (root.mkdir(), (root / "samples.jsonl").write_text(""), root)[2], "meta.json: missing"),
    (lambda root: write_dataset(root, []), "holds no sample"),
    (lambda root: (write_dataset(root, HAND[:2]), (root / "samples.jsonl").open("a").write("{oops\n"), root)[2],
     "samples.jsonl: line 3"),
])
def test_a_bad_train_dataset_is_one_error_naming_the_file(tmp_path: Path, make, words: str) -> None:
    root = make(tmp_path / "train")
    with pytest.raises(ModelSpecError, match=words) as e:
        load_model(f"baseline:constant?fit={root}")
    assert "\n" not in str(e.value) and str(tmp_path / "train") in str(e.value)


# --- the backends -----------------------------------------------------------------------------
def test_specs_of_the_new_floors() -> None:
    assert parse_spec("baseline:blob").target == "blob"
    assert dict(parse_spec("baseline:random-frame?seed=4").options) == {"seed": "4"}
    assert dict(parse_spec("baseline:constant?fit=a?b&c#d").options) == {"fit": "a?b&c#d"}   # verbatim
    for bad, words in (("baseline:constant", "needs its train dataset"), ("baseline:history?fit=", "needs"),
                       ("baseline:blob?x=1", "takes no options"), ("baseline:random-frame?fit=x", "only seed")):
        with pytest.raises(ModelSpecError, match=words):
            parse_spec(bad)


def _answer(model, gt: GroundTruth | None, step: str = "e:1", history: str = ""):
    return parse_action(model.answer(ModelRequest(make_prompt(0, history=history), step, gt)).text)


def test_fitted_floors_answer_the_constant_and_the_history(tmp_path: Path) -> None:
    root = write_dataset(tmp_path / "train", HAND)
    const = load_model(f"baseline:constant?fit={root}")
    assert const.model_id == f"baseline:constant?fit={root}" and const.decoding["fit_samples"] == 12
    pick = GroundTruth("pick", box=(280, 480, 320, 520))
    a = _answer(const, pick)
    assert a.kind == "pick" and a.box == (290.0, 490.0, 310.0, 510.0) and score_step(a, pick).grounding == 1.0
    assert _answer(const, GroundTruth("search_scene_frame", frame=1)).frame == 3
    with pytest.raises(ModelError, match="no ground truth"):
        _answer(const, None)
    hist = load_model(f"baseline:history?fit={root}")
    assert _answer(hist, None, history="after nav").box == (290.0, 490.0, 310.0, 510.0)    # pick, blind
    assert _answer(hist, None, history="after pick").frame == 3
    unseen = _answer(hist, pick, history="something new")
    assert unseen.kind == "nav_to_point" and unseen.box == (290.0, 290.0, 310.0, 310.0)
    assert score_step(unseen, pick).decision is False


def test_random_frame_is_uniform_seeded_per_step_with_the_right_action() -> None:
    model = load_model("baseline:random-frame?seed=2")
    search = GroundTruth("search_scene_frame", frame=4)
    frames = [_answer(model, search, f"ep:{k}").frame for k in range(200)]
    assert set(frames) == set(range(1, 9)) and min(frames.count(f) for f in range(1, 9)) > 10
    assert frames == [_answer(load_model("baseline:random-frame?seed=2"), search, f"ep:{k}").frame
                      for k in range(200)]
    nav = _answer(model, GroundTruth("nav_to_point", box=(0, 900, 20, 920)))
    assert nav.kind == "nav_to_point" and nav.box == CENTER_BOX


def _png(img: np.ndarray) -> bytes:
    ok, data = cv2.imencode(".png", img)
    assert ok
    return data.tobytes()


def test_blob_box_is_the_largest_region_of_the_most_saturated_colour() -> None:
    img = np.full((100, 200, 3), 128, np.uint8)            # grey: no saturation
    assert blob_box(_png(img)) == CENTER_BOX and blob_box(b"not an image") == CENTER_BOX
    img[60:80, 40:80] = (0, 0, 255)                        # red, 20 × 40 px: x 40–79, y 60–79
    img[10:14, 150:154] = (0, 0, 255)                      # a smaller red region
    img[20:30, 100:110] = (255, 0, 0)                      # blue, fewer pixels than red
    assert blob_box(_png(img)) == (200.0, 600.0, 400.0, 800.0)
    tiny = np.full((100, 100, 3), 128, np.uint8)
    tiny[50, 50] = (0, 255, 0)                             # one pixel: widened to 20 units
    x1, y1, x2, y2 = blob_box(_png(tiny))
    assert (x2 - x1, y2 - y1) == (20.0, 20.0) and (x1 + x2) / 2 == 505.0


def _colour_request(task: str, ego: np.ndarray, gt: GroundTruth, scenes: list[np.ndarray] | None = None):
    from owmm_logs.agent.prompt import build_prompt
    from owmm_logs.agent.types import PromptImage
    scenes = scenes or [np.full((40, 40, 3), 128, np.uint8)] * 8
    frames = [PromptImage(_png(img), "png", "scene", i, topic="/owmm/scene_frames/compressed")
              for i, img in enumerate(scenes, 1)]
    ego_image = PromptImage(_png(ego), "png", "ego", 9, topic="/head_camera/rgb/image_raw/compressed")
    prompt = build_prompt(task, frames, ego_image, "")
    return parse_action(load_model("baseline:colour-word").answer(ModelRequest(prompt, "e:1", gt)).text)


def test_colour_word_boxes_the_colour_the_task_names() -> None:
    img = np.full((100, 200, 3), 128, np.uint8)
    img[60:80, 40:80] = (0, 0, 255)                        # red (BGR), x 40–79, y 60–79
    img[10:30, 150:190] = (0, 200, 0)                      # green, x 150–189, y 10–29
    pick, place = GroundTruth("pick", box=(0, 0, 10, 10)), GroundTruth("place", box=(0, 0, 10, 10))
    # the object's own colour word
    a = _colour_request("Move red mug from the green ottoman to the sofa.", img, pick)
    assert a.kind == "pick" and a.box == (200.0, 600.0, 400.0, 800.0)
    # the goal's for a place; the task's first colour word where the thing has none
    assert _colour_request("Move red mug from the table to the green ottoman.", img, place).box == \
        (750.0, 100.0, 950.0, 300.0)
    assert _colour_request("Move striped mug from the green ottoman to the sofa.", img, pick).box == \
        (750.0, 100.0, 950.0, 300.0)
    # no colour in the task, or none of it in view: the centre box
    assert _colour_request("Move striped mug from the oak table to the sofa.", img, pick).box == CENTER_BOX
    assert _colour_request("Move blue mug from the oak table to the sofa.", img, pick).box == CENTER_BOX
    # a search: the scene frame with the most of that colour
    scenes = [np.full((40, 40, 3), 128, np.uint8) for _ in range(8)]
    scenes[5][:20] = (0, 200, 0)
    search = _colour_request("Move plain mug from the green ottoman to the sofa.", img,
                             GroundTruth("search_scene_frame", frame=1), scenes)
    assert search.kind == "search_scene_frame" and search.frame == 6


# --- the command line, on tiny exports ---------------------------------------------------------
@pytest.fixture(scope="module")
def exports(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    from recorders.synthetic import SyntheticSpec, write_synthetic_episode
    from replayers.sft import ExportOptions, Rules, export_sft
    root = tmp_path_factory.mktemp("floors")
    out = {}
    for split, n, seed in (("train", 3, 100), ("test", 2, 200)):
        for i in range(n):
            write_synthetic_episode(root / split / f"ep{i}.mcap", SyntheticSpec(
                episode_id=f"{split}-{i}", seed=seed + i, steps=8, width=64, height=64, split=split))
        out[split] = root / f"sft_{split}"
        export_sft([root / split], ExportOptions(output=out[split], split=None, rules=Rules(all_steps=True)))
    return out


def test_replay_floor_fit_on_a_tiny_export_and_compare(exports: dict[str, Path], tmp_path: Path) -> None:
    run = tmp_path / "run"
    r = run_owmm("replay", "--dataset", str(exports["test"]), "--model", "oracle", "-o", str(run), "--floor",
                 "--floor-fit", str(exports["train"]), "--no-progress")
    assert r.returncode == 0, r.stderr
    train = str(exports["train"])
    floor = json.loads((run / "floor.json").read_text())
    specs = [f["spec"] for f in floor["floors"]]
    assert specs == ["baseline:center", "baseline:random?seed=0", "baseline:random-frame?seed=0", "baseline:blob",
                     "baseline:colour-word",
                     f"baseline:constant?fit={train}", f"baseline:history?fit={train}",
                     f"baseline:history-masked?fit={train}"]
    assert [f["fitted_on"] for f in floor["floors"]] == [None] * 5 + [train] * 3
    fit = load_fit(train)
    assert floor["fit"] == fit.summary() and floor["fit"]["samples"] == 24
    summary = json.loads((run / "summary.json").read_text())
    assert summary["floor"] == floor
    # each floor is an ordinary run, scored by the model's own path
    const = json.loads((run / "floor" / "constant" / "summary.json").read_text())
    assert const["model"] == f"baseline:constant?fit={train}" and const["counts"]["errors"] == 0
    assert const["metrics"] == floor["metrics"][const["model"]]
    assert const["metrics"]["decision_making"]["rate"] == 1.0
    hist = floor["metrics"][f"baseline:history?fit={train}"]
    assert hist["decision_making"]["count"] == summary["metrics"]["decision_making"]["count"]
    assert "baseline:constant (floor, fitted on" in r.stdout
    report = (run / "report.md").read_text()
    assert f"baseline:history (floor, fitted on {train})" in report and f"fitted on `{train}`" in report
    assert "## Beyond the paper" in report
    # compare: the floor rows, marked, the fitted ones with their train set
    c = run_owmm("compare", str(run), "--json")
    assert c.returncode == 0, c.stderr
    rows = json.loads(c.stdout)["single_step"]
    assert [(x["floor"], x["fitted_on"]) for x in rows] == [(False, None)] + [(True, None)] * 5 + [(True, train)] * 3
    assert rows[6]["grounding"]["object"]["hit_rate"] == const["metrics"]["grounding"]["object"]["hit_rate"]
    md = run_owmm("compare", str(run), "--markdown").stdout
    assert f"| baseline:constant (floor, fitted on {train}) | {run} |" in md


def test_in_sample_floors_of_stats_json_are_what_the_fitted_floors_score(exports: dict[str, Path],
                                                                          tmp_path: Path) -> None:
    from replayers.replay import ReplayOptions, replay
    train = exports["train"]
    v = json.loads((train / "stats.json").read_text())["validity"]["fitted_floors_in_sample"]
    assert "in-sample" in v["note"]
    fit = load_fit(train)
    metrics = {}
    for name in ("constant", "history", "history-masked"):
        metrics[name] = replay([], ReplayOptions(model=f"baseline:{name}?fit={train}", run_dir=tmp_path / name,
                                                 dataset=train, progress=False)).summary["metrics"]
    for kind, action in (("object", "pick"), ("receptacle", "place"), ("navigation", "nav_to_point")):
        c = v["constant_point"][kind]
        assert c["action"] == action and tuple(c["point"]) == fit.points[action]
        g = metrics["constant"]["grounding"][kind]
        assert c["grounding"]["count"] == g["count"]
        assert c["grounding"]["mean"] == pytest.approx(g["mean"], abs=1e-9)
        assert c["hit_rate"] == g["hit_rate"]
    h = v["history_decision"]
    assert h["count"] == metrics["history"]["decision_making"]["count"] == 24
    assert h["rate"] == metrics["history"]["decision_making"]["rate"]
    assert h["histories"] == len(fit.actions)
    m = v["masked_history_decision"]
    assert m["rate"] == metrics["history-masked"]["decision_making"]["rate"] and m["histories"] == len(fit.masked_actions)
    assert m["histories"] <= h["histories"]


def test_the_masked_history_hides_the_task_names_only() -> None:
    from owmm_logs.vlm.floor_fit import fit_floors, masked_history
    task = "Move green shape sorter from the oak dining chair to the white dining table."
    h = "The task has started and I am getting closer to the oak dining chair where the green shape sorter is located."
    assert masked_history(h, task) == ("The task has started and I am getting closer to the <source> where the "
                                       "<object> is located.")
    assert masked_history(h, "not an instruction") == h
    other = "Move red mug from the pine shelf to the sofa."
    h2 = "The task has started and I am getting closer to the pine shelf where the red mug is located."
    # two episodes' sentences are one entry once masked; the exact table has two
    fit = fit_floors([(GroundTruth("pick", box=(0.0, 0.0, 10.0, 10.0)), h, task),
                      (GroundTruth("pick", box=(0.0, 0.0, 10.0, 10.0)), h2, other),
                      (GroundTruth("nav_to_point", box=(0.0, 0.0, 10.0, 10.0)), "x", other)])
    assert len(fit.actions) == 3 and len(fit.masked_actions) == 2
    unseen = "Move blue ball from the oak desk to the bed."
    h3 = "The task has started and I am getting closer to the oak desk where the blue ball is located."
    assert fit.action_for(h3) == fit.default_action == "pick"
    assert fit.masked_action_for(h3, unseen) == "pick"


def test_in_sample_floors_by_hand() -> None:
    from replayers.sft.validity import ValidityStats
    v = ValidityStats()
    for gt, h in HAND:
        v.add_label(_truth(gt), h)
    out = v.to_json()["fitted_floors_in_sample"]
    pick = out["constant_point"]["object"]
    assert pick["point"] == [300, 500]
    # distances 200, 0, 500 → scores 1 − d/diag; only the middle box holds (300, 500)
    assert pick["grounding"]["mean"] == pytest.approx(1 - 700 / 3 / DIAG)
    assert pick["hit_rate"] == pytest.approx(1 / 3)
    nav = out["constant_point"]["navigation"]
    assert nav["point"] == [300, 300] and nav["hit_rate"] == 0.0
    assert nav["grounding"]["mean"] == pytest.approx(1 - 100 * math.sqrt(2) / DIAG)
    # "" → search (2 of 3), "after pick" 1/1, "after search" 3/3, "after nav" pick 3 of 5
    assert out["history_decision"] == {"correct": 9, "count": 12, "rate": 0.75, "histories": 4}
    unknown = ValidityStats()
    unknown.add_label(GroundTruth("pick", box=(0, 0, 10, 10)))            # no history: not counted
    assert unknown.to_json()["fitted_floors_in_sample"]["history_decision"]["count"] == 0


def test_floor_fit_user_errors_are_one_line_exit_2(exports: dict[str, Path], tmp_path: Path) -> None:
    (tmp_path / "empty").mkdir()
    for fit, words in ((tmp_path / "nope", "no such dataset folder"), (tmp_path / "empty", "samples.jsonl")):
        r = run_owmm("replay", "--dataset", str(exports["test"]), "--model", "oracle", "-o", str(tmp_path / "run"),
                     "--floor-fit", str(fit), "--no-progress")
        assert r.returncode == 2 and r.stderr.startswith("owmm: error: ") and r.stderr.count("\n") == 1, r.stderr
        assert words in r.stderr and str(fit) in r.stderr and "Traceback" not in r.stderr
        assert not (tmp_path / "run").exists()              # nothing ran


def test_samples_file_names_agree_with_the_export_s_files() -> None:
    from owmm_logs.vlm import floor_fit
    from replayers.sft import dataset_files
    assert (floor_fit.SAMPLES, floor_fit.META, floor_fit.SAMPLE_SCHEMA) == (
        dataset_files.SAMPLES, dataset_files.META, dataset_files.SAMPLE_SCHEMA)
