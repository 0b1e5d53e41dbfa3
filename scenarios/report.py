"""What a scenario run leaves behind: the table it prints and the files it writes.

    print(format_table(result))              # estimators x metrics by phase, then the verdicts
    write_report(result, Path("out/scenarios/occlusion_walk"), video=True)

Files (in `out_dir`): report.json (the scenario, seed, per-estimator scores, seconds and errors,
verdicts, passed; strict JSON), junit.xml (a testsuite per scenario, a testcase per criterion and
per estimator run, so CI shows them), errors.png (error over time, phases shaded:
scenarios.plots.plot_errors) and, with `video`, video.mp4 (scenarios.video.write_video). Every file
is made under a temporary name and they are moved into place together at the end: a run that fails
half-way leaves the folder as it was. `check_out_dir` refuses a folder that cannot be written
before anything is simulated.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
import xml.etree.ElementTree as ET
from contextlib import ExitStack
from pathlib import Path
from typing import TYPE_CHECKING

from sim.atomic import atomic_path
from sim.errors import ConfigError

if TYPE_CHECKING:
    from scenarios.runner import ScenarioResult

REPORT_FILES = {"report": "report.json", "junit": "junit.xml", "plot": "errors.png", "video": "video.mp4"}
PLOT_METRICS = ("mpjpe_mm", "te_cm")
VERDICT_MARK = {"pass": "pass", "acceptable": "acceptable", "fail": "FAIL", "n/a": "n/a"}


def check_out_dir(out_dir: str | os.PathLike) -> Path:
    """`out_dir` as a Path once it is known to be a folder this process can write into (made if
    missing); otherwise one ConfigError naming it. Call it before the work that fills it."""
    path = Path(out_dir)
    if path.exists() and not path.is_dir():
        raise ConfigError(f"--out {path}: is a file, not a folder for the report")
    try:
        path.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".write_probe.", dir=path)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise ConfigError(f"--out {path}: cannot write the report there ({exc.strerror or exc})") from None
    return path


# ----------------------------------------------------------------------------------- table

def _grid(rows: list[list[str]], left: int = 2) -> list[str]:
    """Rows of cells as aligned text: the first `left` columns left-aligned, the rest right-aligned."""
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    return ["  ".join(c.ljust(w) if i < left else c.rjust(w) for i, (c, w) in enumerate(zip(r, widths))).rstrip()
            for r in rows]


def _number(value: float) -> str:
    return f"{value:.1f}" if abs(value) >= 10 or value == 0 else f"{value:.2f}"


def format_table(result: "ScenarioResult") -> str:
    """One table for the run: a row per estimator and metric, a column per phase that has frames
    (with the frames per phase and each run's re-entry recovery and time), a line per failed run,
    then each criterion with its measured value and pass / acceptable / fail (n/a: not measured)."""
    from scenarios.metrics import ALL_PHASES, METRICS
    from scenarios.runner import measured_text

    s = result.scenario
    rec = result.recording
    scored = [r for r in result.runs.values() if r.ok]
    frames = scored[0].scores.frames if scored else {}
    phases = [p for p in ALL_PHASES if frames.get(p, 0) > 0]
    duration = float(rec["time_s"][-1] - rec["time_s"][0]) if rec.num_frames else 0.0
    lines = [f"scenario {s.name} v{s.version}  seed {result.seed}  {duration:.1f} s, {rec.num_frames} IMU frames"
             f"  -  {s.description}"]
    if scored:
        rows = [["estimator", "metric"] + phases, ["", "frames"] + [str(frames[p]) for p in phases]]
        truth_rows = [m for m in METRICS if "_gt_" in m]  # the truth's own, not an estimate's
        for run in scored:
            first = True
            for m in METRICS:
                if m in truth_rows:
                    continue
                vals = run.scores.values.get(m, {})
                rows.append([run.name if first else "", m] + [_number(vals[p]) if p in vals else "-" for p in phases])
                first = False
            rec_s = run.scores.recovery_s
            text = ", ".join(measured_text(math.inf if r is None else r) for r in rec_s) if rec_s else "no re-entry"
            rows.append(["", "recovery_s"] + [text if p == "overall" else "" for p in phases])
            rows.append(["", "seconds"] + [f"{run.seconds:.1f}" if p == "overall" else "" for p in phases])
        vals0 = scored[0].scores.values
        for i, m in enumerate(truth_rows):  # the truth's own jitter and foot skate: the reference
            vals = vals0.get(m, {})
            rows.append(["(truth)" if i == 0 else "", m] + [_number(vals[p]) if p in vals else "-" for p in phases])
        lines += _grid(rows)
    for run in result.runs.values():
        if not run.ok:
            lines.append(f"{run.name}: FAILED RUN: {run.error}")
    if result.verdicts:
        lines.append("")
        lines.append("criteria")
        rows = [[VERDICT_MARK[v], c.label, measured_text(value)] for c, value, v in result.verdicts]
        lines += ["  " + line for line in _grid([["verdict", "criterion", "measured"]] + rows)]
    counts = {v: sum(1 for *_, x in result.verdicts if x == v) for v in VERDICT_MARK}
    lines.append(f"result: {'PASSED' if result.passed else 'FAILED'}  "
                 f"({', '.join(f'{n} {v}' for v, n in counts.items())}; "
                 f"{sum(not r.ok for r in result.runs.values())} failed run(s))")
    return "\n".join(lines)


# ----------------------------------------------------------------------------------- files

def junit_xml(result: "ScenarioResult", suite_name: str | None = None) -> str:
    """The run as JUnit XML: a testsuite (the scenario) with a testcase per criterion ("fail" a
    <failure>, "n/a" <skipped>, "acceptable" passes with the margin in <system-out>) and one per
    estimator run (an <error> when the run failed)."""
    from scenarios.runner import RECOVERY_METRIC, measured_text

    s = result.scenario
    name = suite_name or s.name
    cases = []
    for c, value, verdict in result.verdicts:
        case = ET.Element("testcase", classname=f"scenario.{name}", name=c.label, time="0")
        measured = measured_text(value)
        if verdict == "fail":
            run = result.runs.get(c.estimator)
            why = (f"the {c.estimator} run failed: {run.error}" if run is not None and not run.ok
                   else f"measured {measured} > acceptable {c.acceptable_max:g}")
            ET.SubElement(case, "failure", message=why + ("" if c.required else " (optional criterion)"),
                          type="criterion")
        elif verdict == "n/a":
            if c.estimator not in result.runs:
                why = f"{c.estimator} was not run"
            elif c.metric == RECOVERY_METRIC:
                why = "no value: the person never re-enters the view in this session"
            else:
                why = f"no value: phase '{c.phase}' has no frames with a value in this session"
            ET.SubElement(case, "skipped", message=why)
        else:
            out = ET.SubElement(case, "system-out")
            out.text = f"{verdict}: measured {measured} (pass <= {c.pass_max:g}, acceptable <= {c.acceptable_max:g})"
        cases.append(case)
    for run in result.runs.values():
        case = ET.Element("testcase", classname=f"scenario.{name}.run", name=f"run {run.name}",
                          time=f"{run.seconds:.3f}")
        if not run.ok:
            err = ET.SubElement(case, "error", message=run.error, type=run.error.split(":", 1)[0])
            err.text = run.error
        cases.append(case)
    count = {k: sum(1 for c in cases if c.find(k) is not None) for k in ("failure", "error", "skipped")}
    total_s = sum(r.seconds for r in result.runs.values())
    root = ET.Element("testsuites", name="scenarios", tests=str(len(cases)), failures=str(count["failure"]),
                      errors=str(count["error"]), skipped=str(count["skipped"]), time=f"{total_s:.3f}")
    suite = ET.SubElement(root, "testsuite", name=name, tests=str(len(cases)), failures=str(count["failure"]),
                          errors=str(count["error"]), skipped=str(count["skipped"]), time=f"{total_s:.3f}")
    props = ET.SubElement(suite, "properties")
    for key, val in (("scenario_version", s.version), ("seed", result.seed), ("passed", result.passed)):
        ET.SubElement(props, "property", name=key, value=str(val).lower() if isinstance(val, bool) else str(val))
    suite.extend(cases)
    ET.indent(root)
    return ET.tostring(root, encoding="unicode", xml_declaration=True) + "\n"


def write_report(result: "ScenarioResult", out_dir: str | os.PathLike, video: bool = False,
                 progress: bool = False) -> dict[str, Path]:
    """Write report.json, junit.xml, errors.png and (with `video`) video.mp4 into `out_dir`; the
    paths by kind (REPORT_FILES). All or nothing: every file is made under a temporary name first
    and they replace the old ones only once all are made, report.json last (if moving one fails,
    the old report.json stays, with the files it lists). Any OSError: one ConfigError naming it."""
    out = check_out_dir(out_dir)
    targets = {k: out / f for k, f in REPORT_FILES.items() if k != "video" or video}
    report = result.to_dict()
    report["files"] = {k: p.name for k, p in targets.items()}
    text = json.dumps(report, indent=2, allow_nan=False) + "\n"  # NaN or inf here is a bug: refuse it
    try:
        with ExitStack() as stack:  # on any error every temporary file is removed, the old files stay
            tmp = {k: stack.enter_context(atomic_path(p)) for k, p in targets.items()}
            tmp["report"].write_text(text, encoding="utf-8")
            tmp["junit"].write_text(junit_xml(result), encoding="utf-8")
            _plot(result, tmp["plot"])
            if video:
                from scenarios.video import write_video

                write_video(result.recording, {n: r.estimate for n, r in result.runs.items() if r.ok},
                            tmp["video"], progress=progress)
    except OSError as exc:  # e.g. the disk filled up: nothing was replaced
        raise ConfigError(f"--out {out}: could not write the report ({exc.strerror or exc}); "
                          "the folder is as it was") from None
    return targets


def _plot(result: "ScenarioResult", path: Path) -> None:
    from scenarios.plots import plot_errors

    rec = result.recording
    errors = {n: r.errors for n, r in result.runs.items() if r.ok}
    failed = [n for n, r in result.runs.items() if not r.ok]
    title = f"{result.scenario.name} (seed {result.seed})" + (f"; failed: {', '.join(failed)}" if failed else "")
    plot_errors(rec["time_s"], result.imu_phase, errors, path, title=title, metrics=PLOT_METRICS)
