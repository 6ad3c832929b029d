"""report.md (for people) and junit.xml (for CI) of a replay run.

The report's first table has the shape of the paper's Table 1 (single-step
evaluation: ego-centric decision-making, image retrieval, affordance grounding for
object / receptacle / navigation), one row per model; the baseline's row follows when
there is one. Both files are pure functions of summary and regression, so they are
as deterministic as those.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any
from xml.etree import ElementTree as ET

from owmm_logs.metrics import GROUNDING_ORDER
from replayers.replay.regress import DEFAULT_BOX_THRESHOLD, DEFAULT_TOLERANCES
from replayers.replay.summary import (
    DETAIL_HEADERS,
    TABLE_HEADERS,
    detail_rows,
    floor_entries,
    floor_label,
    mean_std,
    pct,
    table_rows,
)


def _md_table(headers: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    def line(cells: Sequence[str]) -> str:
        return "| " + " | ".join(str(c).replace("|", "\\|") for c in cells) + " |"
    return [line(headers), "|" + "|".join("---" for _ in headers) + "|", *(line(r) for r in rows)]


def _table1_row(name: str, summary: Mapping[str, Any]) -> list[str]:
    m = summary["metrics"]
    return [name, pct(m["decision_making"]["rate"]), pct(m["image_retrieval"]["rate"]),
            *(mean_std(m["grounding"][k]) for k in GROUNDING_ORDER)]


def _num(v: Any) -> str:
    return "—" if v is None else f"{v:.4f}" if isinstance(v, float) else str(v)


def render_report(summary: Mapping[str, Any], regression: Mapping[str, Any] | None = None,
                  baseline_summary: Mapping[str, Any] | None = None) -> str:
    """The Markdown report."""
    out = [f"# Offline replay: {summary['model']}", ""]
    c = summary["counts"]
    out += [f"{c['episodes']} episode(s) from {c['logs']} log(s), {c['steps']} step(s): {c['scored']} scored "
            f"against ground truth, {c['errors']} error(s), {c['drifted']} with drifted input, "
            f"{c['skipped_logs']} log(s) skipped.", ""]
    if summary.get("layouts"):
        out += [f"Prompt content layout: {', '.join(f'`{x}`' for x in summary['layouts'])}"
                + (f"; answers ended: {', '.join(f'{k} {v}' for k, v in summary['finish_reasons'].items())}"
                   if summary.get("finish_reasons") else "")
                + (f"; server model: {', '.join(summary['served_models'])}" if summary.get("served_models") else "")
                + ".", ""]
    if summary.get("stopped"):
        out += [f"**Stopped early**: {summary['stopped']}.", ""]
    out += ["## Single-step evaluation (as the paper's Table 1)", ""]
    rows = [_table1_row(summary["model"], summary)]
    if baseline_summary is not None:
        rows.append(_table1_row(f"baseline: {baseline_summary.get('model')}", baseline_summary))
    out += _md_table(["Model", "Ego-centric decision-making", "Image retrieval",
                      "Affordance grounding: object", "receptacle", "navigation"], rows)
    out += ["", "Decision-making counts unparseable answers as wrong; image retrieval is over "
            "`search_scene_frame` steps; grounding is `s = 1[valid]·(1 − d/diag)` (mean ± std, "
            "diag = 1000·√2), by the ground truth's action (object = pick, receptacle = place, "
            "navigation = nav_to_point). Steps that errored are counted, not scored.", ""]
    floor = summary.get("floor")
    if floor:
        out += _floor_section(floor)
    out += ["## Beyond the paper: hit rate, IoU and 95% intervals", ""]
    named = [(summary["model"], summary["metrics"])]
    if baseline_summary is not None:
        named.append((f"baseline: {baseline_summary.get('model')}", baseline_summary["metrics"]))
    if floor:
        named += [(floor_label(f["spec"], f.get("fitted_on")), floor["metrics"][f["spec"]])
                  for f in floor_entries(floor)]
    out += _md_table(["Model", *DETAIL_HEADERS], [[name, *r] for name, m in named for r in detail_rows(m)])
    out += ["", "Hit rate: the predicted box centre lies inside the ground-truth box; IoU: of the predicted "
            "and ground-truth boxes (both 0 for a wrong action or an invalid box). Intervals: 95% percentile "
            "bootstrap, 1000 resamples, fixed seed.", ""]
    out += ["## By split and scene", ""]
    out += _md_table(TABLE_HEADERS[:1] + ["steps", "scored", "errors", "decision", "retrieval",
                                          "object", "receptacle", "navigation"], table_rows(summary))
    a = summary["agreement_with_log"]
    out += ["", "## Agreement with the logged actions", "",
            f"{a['same_action']} of {a['compared']} answered steps chose the logged action "
            f"({pct(a['same_action_rate'])}); {a['frame_changed']} changed the scene frame; box centres "
            f"moved {_num(a['box_center_moved_mean'])} units on average over {a['box_compared']} boxes.", ""]
    if summary["drift"]:
        out += ["## Input drift", "", "The rebuilt request differed from the logged one; the logged prompt "
                "was sent (or, with --strict, the step was not replayed).", ""]
        out += _md_table(["input", "steps"], [[k, str(v)] for k, v in summary["drift"].items()])
        out.append("")
    if summary["errors"]:
        out += ["## Errors", ""]
        out += _md_table(["episode", "step", "reason"],
                         [[e["episode_id"], str(e["step"]), e["error"]] for e in summary["errors"]])
        out.append("")
    if summary["skipped"]:
        out += ["## Skipped logs", ""]
        out += _md_table(["log", "reason"], [[s["log"], s["reason"]] for s in summary["skipped"]])
        out.append("")
    out += _regression_section(regression)
    return "\n".join(out).rstrip() + "\n"


def _floor_section(floor: Mapping[str, Any]) -> list[str]:
    out = ["## The floor: trivial baselines on the same inputs", ""]
    named = [(str(floor.get("model")), floor["metrics"].get(floor.get("model")))]
    named += [(floor_label(f["spec"], f.get("fitted_on")), floor["metrics"][f["spec"]])
              for f in floor_entries(floor)]
    rows = [[name, pct(m["decision_making"]["rate"]), pct(m["image_retrieval"]["rate"]),
             *(mean_std(m["grounding"][k]) for k in GROUNDING_ORDER),
             " / ".join(pct(m["grounding"][k].get("hit_rate")) for k in GROUNDING_ORDER)]
            for name, m in named if m is not None]
    out += _md_table(["Model", "Ego-centric decision-making", "Image retrieval", "Affordance grounding: object",
                      "receptacle", "navigation", "Hit rate: object / receptacle / navigation"], rows)
    fit = floor.get("fit")
    if fit:
        pts = ", ".join(f"{a} ({p[0]}, {p[1]})" for a, p in (fit.get("points") or {}).items())
        out += ["", f"The fitted floors were fitted on `{fit.get('dataset')}` ({fit.get('samples')} samples): "
                f"constant points {pts}; constant frame {fit.get('frame')}; {fit.get('histories')} distinct "
                f"histories (unseen: {fit.get('default_action')})."]
    out += [""]
    for p in floor.get("problems") or []:
        out.append(f"- {p}")
    if floor.get("problems"):
        out.append("")
    return out


def _regression_section(regression: Mapping[str, Any] | None) -> list[str]:
    defaults = ", ".join(f"{k} {v:g}" for k, v in DEFAULT_TOLERANCES.items())
    out = ["## Regression", ""]
    if regression is None:
        return out + [f"No baseline given. Default tolerances: {defaults}; a step's box centre counts "
                      f"as moved beyond {DEFAULT_BOX_THRESHOLD:g} units (override with --tolerance NAME=VALUE).", ""]
    verdict = "**REGRESSION**" if regression["regression"] else "no regression"
    out += [f"Against {regression['baseline']['run']} ({regression['baseline']['model']}): {verdict}.", "",
            f"Default tolerances: {defaults}; box threshold {DEFAULT_BOX_THRESHOLD:g} units. "
            f"This run used: " + ", ".join(f"{k} {v:g}" for k, v in regression["tolerances"].items())
            + f"; box {regression['box_threshold']:g}.", ""]
    out += _md_table(["metric", "baseline", "current", "delta", "tolerance", "status"],
                     [[m["metric"], _num(m["baseline"]), _num(m["current"]), _num(m["delta"]),
                       f"{m['tolerance']:g}", m["status"]] for m in regression["metrics"]])
    s = regression["steps"]
    out += ["", f"Steps: {s['compared']} compared, {s['changed']} changed, {s['regressed']} regressed, "
            f"{s['missing']} missing, {s['new']} new.", ""]
    if s["listed"]:
        out += _md_table(["episode", "step", "changes", "regressed", "why"],
                         [[e["episode_id"], str(e["step"]), ", ".join(e["changes"]),
                           "yes" if e["regressed"] else "no", "; ".join(e["why"])] for e in s["listed"]])
        out.append("")
    return out


def render_junit(summary: Mapping[str, Any], regression: Mapping[str, Any] | None = None) -> bytes:
    """JUnit XML: one test case per episode (an error when its log was skipped or a
    step errored) and, with a baseline, one per metric and one for the steps (a failure
    when they regressed). No timestamps or host names."""
    suites = ET.Element("testsuites", name="owmm replay")
    eps = ET.SubElement(suites, "testsuite", name="owmm.replay.episodes")
    by_ep: dict[str, list[Mapping[str, Any]]] = {}
    for e in summary["errors"]:
        by_ep.setdefault(str(e["episode_id"]), []).append(e)
    n_err = 0
    cases: list[tuple[str, ET.Element]] = []
    counts = summary.get("errors_by_episode") or {ep: len(v) for ep, v in by_ep.items()}
    for ep in summary.get("episode_ids", []):
        case = ET.Element("testcase", classname="owmm.replay", name=ep)
        if counts.get(ep):
            n_err += 1
            err = ET.SubElement(case, "error", message=f"{counts[ep]} step(s) errored")
            listed = by_ep.get(ep, [])
            err.text = "\n".join(f"step {e['step']}: {e['error']}" for e in listed) + (
                f"\n… {counts[ep] - len(listed)} more not listed" if counts[ep] > len(listed) else "")
        cases.append((ep, case))
    for s in summary["skipped"]:
        case = ET.Element("testcase", classname="owmm.replay", name=s["log"])
        ET.SubElement(case, "error", message="log skipped").text = s["reason"]
        n_err += 1
        cases.append((s["log"], case))
    for _, case in cases:
        eps.append(case)
    eps.set("tests", str(len(cases)))
    eps.set("errors", str(n_err))
    eps.set("failures", "0")
    if regression is not None:
        reg = ET.SubElement(suites, "testsuite", name="owmm.replay.regression")
        fails = 0
        for m in regression["metrics"]:
            case = ET.SubElement(reg, "testcase", classname="owmm.replay.metric", name=m["metric"])
            if m["status"] == "regressed":
                fails += 1
                ET.SubElement(case, "failure", message=f"{m['metric']}: {_num(m['baseline'])} → "
                              f"{_num(m['current'])} (tolerance {m['tolerance']:g})")
            elif m["status"] == "n/a":
                ET.SubElement(case, "skipped", message="not computable in one of the runs")
        s = regression["steps"]
        case = ET.SubElement(reg, "testcase", classname="owmm.replay.steps", name="steps")
        if s["regressed"]:
            fails += 1
            f = ET.SubElement(case, "failure", message=f"{s['regressed']} of {s['compared']} step(s) regressed")
            f.text = "\n".join(f"{e['episode_id']} step {e['step']}: {', '.join(e['changes'])} — "
                               f"{'; '.join(e['why'])}" for e in s["listed"] if e["regressed"])
        reg.set("tests", str(len(regression["metrics"]) + 1))
        reg.set("failures", str(fails))
        reg.set("errors", "0")
    ET.indent(suites)
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(suites, encoding="utf-8") + b"\n"
