#!/usr/bin/env python
"""Evaluate the shipped estimators on sessions never used in training and write docs/RESULTS.md.

    python scripts/evaluate_estimators.py                       # every part, then docs/RESULTS.md (~1 h on 2 cores)
    python scripts/evaluate_estimators.py --parts test,walk     # only these parts (the others' saved figures are kept)
    python scripts/evaluate_estimators.py --render-only         # docs/RESULTS.md from the saved parts

Parts (each saved as out/evaluation/PART.json, then all of them rendered into docs/RESULTS.md):
  test     the test split of examples/datasets/default.yaml (other seeds, other motions than training), every estimator
  walk     examples/datasets/walk_eval.yaml: procedural walks with the default sensor profiles (in-view MPJPE)
  bandai   examples/datasets/bandai_eval.yaml: the Bandai clips of ../shared/motions (skipped when absent)
  reentry  examples/datasets/reentry_eval.yaml: walking out of a static camera's view and back in at another place
  unseen   the sit_still_unseen and bend_unseen scenarios over several seeds (feedback P1 while unseen)
  speed    scripts/benchmark_estimators.py --part speed: steps/s per variant on one CPU thread
  long     scripts/benchmark_estimators.py --part long: a 30-minute stream through robustcap
  scenarios  every built-in scenario (scenarios/builtin; real_* ones when their clips are present) with
           every estimator, its pinned seed: docs/SCENARIO_RESULTS.md
The session parts run one Ray task per session or scenario (--workers); speed and long run alone.
"""

from __future__ import annotations

import argparse
import datetime
import json
import math
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

from sim.atomic import write_text_atomic  # noqa: E402
from sim.cli_args import whole_number  # noqa: E402
from sim.errors import TestbedError  # noqa: E402

DATASETS = ROOT / "examples/datasets"
ALL_ESTIMATORS = ("robustcap", "imu_only", "vision_only", "no_dual_coordinate", "no_feedback_p1", "no_feedback_t3",
                  "no_optimization", "imu_segments")
MAIN = ("robustcap", "imu_only", "vision_only")
SESSION_PARTS = {
    # part -> (dataset spec or scenario names, split, default session count, estimators)
    "test": ("default.yaml", "test", 30, ALL_ESTIMATORS),
    "walk": ("walk_eval.yaml", "test", 16, MAIN),
    "bandai": ("bandai_eval.yaml", "test", 20, MAIN),
    "reentry": ("reentry_eval.yaml", "test", 12, ("robustcap", "no_feedback_t3", "imu_only")),
}
UNSEEN_SCENARIOS = ("sit_still_unseen", "bend_unseen")
UNSEEN_ESTIMATORS = ("robustcap", "no_feedback_p1", "imu_only")
PARTS = (*SESSION_PARTS, "unseen", "scenarios", "speed", "long")
UNSEEN_PHASES = ("hidden", "out_of_view", "dark")
PHASE_ORDER = ("visible", "partly_occluded", "hidden", "out_of_view", "dark", "reentry", "overall")


def parse_args(argv):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--parts", default=",".join(PARTS), help=f"comma-separated, of {', '.join(PARTS)}")
    p.add_argument("--sessions", type=whole_number(1), default=None, help="sessions per dataset part (default: each part's)")
    p.add_argument("--seeds", type=whole_number(1), default=5, help="seeds per scenario of the unseen part")
    p.add_argument("--workers", type=whole_number(1), default=2, help="Ray workers for the session parts")
    p.add_argument("--minutes", type=float, default=30.0, help="length of the long stream")
    p.add_argument("--out", type=Path, default=ROOT / "out/evaluation", help="folder of the saved parts")
    p.add_argument("--results", type=Path, default=ROOT / "docs/RESULTS.md")
    p.add_argument("--scenario-results", type=Path, default=ROOT / "docs/SCENARIO_RESULTS.md")
    p.add_argument("--render-only", action="store_true")
    args = p.parse_args(argv)
    args.parts = [x.strip() for x in args.parts.split(",") if x.strip()]
    bad = [x for x in args.parts if x not in PARTS]
    if bad:
        p.error(f"--parts: unknown {', '.join(bad)}; parts are {', '.join(PARTS)}")
    return args


# ----------------------------------------------------------------------------------- parts

def run_session_part(part: str, args) -> dict:
    from scenarios.evaluate import evaluate_dataset

    spec, split, count, estimators = SESSION_PARTS[part]
    if part == "bandai" and not (ROOT.parent / "shared/motions/bandai").is_dir():
        return {"part": part, "skipped": "../shared/motions/bandai is absent"}
    t0 = time.time()
    pool = evaluate_dataset(DATASETS / spec, split, estimators, count=args.sessions or count, workers=args.workers,
                            progress=part)
    return {"part": part, "spec": f"examples/datasets/{spec}", "split": split, "estimators": list(estimators),
            "wall_s": round(time.time() - t0, 1), "pool": pool.to_dict()}


def run_unseen_part(args) -> dict:
    from scenarios import registry
    from scenarios.evaluate import Pool, evaluate_spec

    out = {"part": "unseen", "seeds": list(range(args.seeds)), "estimators": list(UNSEEN_ESTIMATORS), "scenarios": {}}
    for name in UNSEEN_SCENARIOS:
        scenario = registry.get(name)
        base = scenario.session.seed
        pool = evaluate_spec(scenario.session, [base + k for k in range(args.seeds)], UNSEEN_ESTIMATORS,
                             workers=args.workers, progress=name)
        out["scenarios"][name] = pool.to_dict()
    return out


def _scenario_report(name: str, estimators: tuple[str, ...]) -> dict:
    from scenarios import registry
    from scenarios.runner import run_scenario

    result = run_scenario(registry.get(name), estimators=estimators)
    return {"report": result.to_dict(), "verdicts": [
        {"label": c.label, "estimator": c.estimator, "value": value, "verdict": verdict, "required": c.required}
        for c, value, verdict in result.verdicts]}


def run_scenarios_part(args) -> dict:
    from scenarios import registry
    from scenarios.suite import parallel_map

    names = [n for n in registry.names() if registry.get(n).available()]
    skipped = [n for n in registry.names() if n not in names]
    t0 = time.time()
    results = parallel_map(_scenario_report, [(n, ALL_ESTIMATORS) for n in names], workers=args.workers,
                           progress=True, desc="scenarios")
    failed = [f"{n}: {r.get('error')}" for n, r in zip(names, results) if "report" not in r]
    if failed:
        raise TestbedError("scenarios part: " + "; ".join(failed))
    out = dict(zip(names, results))
    return {"part": "scenarios", "estimators": list(ALL_ESTIMATORS), "skipped": skipped,
            "wall_s": round(time.time() - t0, 1), "scenarios": {n: out[n] for n in names}}


def render_scenarios(part: dict, meta: dict) -> str:
    from scenarios import registry

    lines = ["# Results of the built-in scenarios", "",
             "Generated by `python scripts/evaluate_estimators.py --parts scenarios` (figures: out/evaluation/scenarios.json):",
             "every built-in scenario (docs/SCENARIOS.md) with its pinned seed, simulated once and run through every",
             "estimator with the shipped weights, scored by `scenarios.metrics` (docs/METRICS.md) per camera phase;",
             "then each scenario's criteria. `python scripts/run_scenario.py NAME --estimator ...` gives the same numbers.", ""]
    if meta:
        lines += [f"Computed at commit `{part.get('commit', meta.get('commit'))}` on {meta.get('machine')}, "
                  f"{part['wall_s']} s in all.", ""]
    if part.get("skipped"):
        lines += ["Skipped (their clips are absent): " + ", ".join(f"`{n}`" for n in part["skipped"]) + ".", ""]
    for name, data in part["scenarios"].items():
        rep = data["report"]
        runs = rep.get("estimators") or rep.get("runs") or {}
        frames = rep["recording"]["phase_frames"]
        phases = [p for p in PHASE_ORDER if frames.get(p)]
        lines += [f"## {name}", "", registry.describe(name), "",
                  f"{rep['recording']['duration_s']:.1f} s, seed {rep['seed']}; frames per phase: "
                  + ", ".join(f"{p} {frames[p]}" for p in phases) + ".", ""]
        for metric in ("mpjpe_mm", "te_cm"):
            lines += [f"| {metric} | " + " | ".join(phases) + " |", "|---|" + "---|" * len(phases)]
            for est_name, run in (runs.items() if isinstance(runs, dict) else ((r["name"], r) for r in runs)):
                if not run.get("ok", run.get("scores") is not None):
                    lines.append(f"| `{est_name}` | failed: {str(run.get('error'))[:80]} |")
                    continue
                values = run["scores"]["values"].get(metric, {})
                lines.append(f"| `{est_name}` | " + " | ".join(_fmt(values.get(p)) for p in phases) + " |")
            lines.append("")
        if data["verdicts"]:
            lines += ["| criterion | measured | verdict |", "|---|---|---|"]
            lines += [f"| {v['label']} | {_fmt(v['value'], 2)} | {v['verdict']} |"
                      for v in data["verdicts"]]
            lines.append("")
    return "\n".join(lines).rstrip() + "\n"


def run_benchmark(part: str, args) -> dict:
    cmd = [sys.executable, str(ROOT / "scripts/benchmark_estimators.py")]
    cmd += ["--part", "speed", "--configs", "default"] if part == "speed" else \
           ["--part", "long", "--minutes", f"{args.minutes:g}", "--config", "default"]
    t0 = time.time()
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if proc.returncode:
        raise TestbedError(f"{' '.join(cmd)} failed ({proc.returncode}): {proc.stderr.strip()[-500:]}")
    rows = [json.loads(line) for line in proc.stdout.splitlines() if line.startswith("{")]
    return {"part": part, "command": "python scripts/benchmark_estimators.py " + " ".join(cmd[2:]),
            "wall_s": round(time.time() - t0, 1), "rows": rows}


# ----------------------------------------------------------------------------------- rendering

def _fmt(v, digits=1) -> str:
    return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.{digits}f}"


def _pool(part: dict):
    from scenarios.evaluate import Pool

    return Pool.from_dict(part["pool"])


def _unseen_mean(pool, est: str, metric: str) -> float | None:
    s = sum(pool.sums.get(est, {}).get(metric, {}).get(p, 0.0) for p in UNSEEN_PHASES)
    n = sum(pool.counts.get(est, {}).get(metric, {}).get(p, 0) for p in UNSEEN_PHASES)
    return s / n if n else None


def _phase_table(pool, estimators, metric: str) -> list[str]:
    est0 = estimators[0]
    phases = [p for p in PHASE_ORDER if pool.frames(p, est0, metric)]
    lines = [f"| {metric} | " + " | ".join(phases) + " |", "|---|" + "---|" * len(phases),
             "| frames | " + " | ".join(str(pool.frames(p, est0, metric)) for p in phases) + " |"]
    for est in estimators:
        if est in pool.sums:
            lines.append(f"| `{est}` | " + " | ".join(_fmt(pool.mean(est, metric, p)) for p in phases) + " |")
    return lines


def _claim(text: str, holds: bool | None, figures: str) -> str:
    mark = "n/a" if holds is None else ("holds" if holds else "**does not hold**")
    return f"| {text} | {figures} | {mark} |"


MARGIN = 0.02  # a comparison holds when the first figure is lower by more than this fraction
# Where the comparisons fail and why: the diagnosis of the figures above (docs/ESTIMATORS.md has the
# measurements behind it); rewrite it when the estimator changes.
WHY_NOT = """### Where they do not hold, and why

- **The T3 feedback** (`no_feedback_t3` within 2 % of `robustcap`, so the ablation order also fails
  at its middle step on TE). T3 as trained (2 s windows from the true start, the authors' practice)
  carries its state rather than reading depth from the keypoints: run alone from a correct start it
  drifts metres within seconds even in full view (fast_motion: 2.3 m after 3 s; docs/ESTIMATORS.md,
  "T3's horizon"). The optimisation's per-frame keypoint fit therefore places the body (its
  translation has no prior by default), and T3, fed the synthesised keypoints or not, barely reaches
  the output. Giving T3 a say (a translation prior of 3 per m^2 with T3 restarted on re-entry) makes
  the feedback win in the re-entry scenarios (out_of_view_reentry 52 vs 56 cm, long_out_of_view 49
  vs 52) but raised TE on the evaluation sets (reentry_eval 200 vs 197 cm after re-entry, against
  182 with the default, and 71 against 63 cm in view; the test split while hidden 186 against 164),
  so it is not the default
  (docs/ESTIMATORS.md, "Optimisation"). Retraining T3 from rest, also with the torso's
  weak-perspective position as input, left it at about 1 m RMS in view: no better source than the
  keypoint fit. What would change it: a T3 trained on long windows with re-entries, so that it
  tracks rather than carries.
- **The P1 feedback** (sitting or bending while unseen: `no_feedback_p1` within noise of
  `robustcap`). P1 keeps the seated and bent poses by itself from the static IMU signals, and a
  re-initialised P1 returns to its own estimate within about 3 s: in a study (not shipped) P1
  re-initialised from the last confident P2 joints at the moment vision was lost gave the same
  hidden MPJPE on sit_still_unseen (36.6 against 36.5 mm), and P1 re-initialised from a poor P2
  (150 mm, a person seated behind a table) was back at its own 80 mm 3 s later. A state reset cannot
  carry over a 20 s unseen period. What would change it: a P1 that holds a state over long windows
  (trained on 10 s or longer sequences), or a case where P1's own estimate is wrong and P2's right.
- **Bandai clips** (1.8x the walking MPJPE, PA-MPJPE 80 against 21 mm): the motion style is outside
  the training data, not an import defect (knee direction, toe-out and hip angles match the CMU
  walks). Narrow and crossing steps (median ankle spacing <= 0.02 m against the procedural walks'
  fixed 0.20 m) carry the largest errors (the 'feminine' catwalk: legs 192 mm, the estimator puts
  the feet apart), then hands carried wide, a hunched posture and the non-walking gestures (bow,
  wave, guide: 127-163 mm). The audit also found the retargeted soles tilted in stance (Bandai 15-18
  deg toe-down, CMU 5-14 deg toe-up). The branch `procedural-style` widens the procedural walks'
  style (step width -0.05 to 0.35 m with crossing steps, arm abduction and swing, elbow flexion,
  trunk lean, head pitch) and levels the soles; retraining on it is the next step."""


def _lower(a, b) -> bool | None:
    return None if a is None or b is None else a < (1.0 - MARGIN) * b


def render(parts: dict, args) -> str:
    lines = ["# Results", "",
             "Generated by `python scripts/evaluate_estimators.py` (the figures of each part: out/evaluation/PART.json).",
             "Every session here is one the networks never saw: test splits draw motion seeds and files apart from",
             "training (docs/DATASET.md, Splits), the Bandai clips are never trained on (non-commercial licence),",
             "and the scenarios are simulated with their own seeds. Scores: `scenarios.metrics` (docs/METRICS.md),",
             "pooled over the sessions of a part frame by frame (`scenarios.evaluate.Pool`), per camera phase.",
             "Weights: the shipped estimator/weights/*.pt (their manifests: estimator/weights/*.json).", ""]
    meta = parts.get("_meta", {})
    if meta:
        lines += [f"Rendered {meta.get('date')} at commit `{meta.get('commit')}` on {meta.get('machine')}; each part "
                  "names the commit its figures were computed at.", ""]
    claims = []
    test = parts.get("test")
    if test and "pool" in test:
        pool = _pool(test)
        for phase in ("visible", "partly_occluded"):
            for metric in ("mpjpe_mm", "te_cm"):
                a, b = pool.mean("robustcap", metric, phase), pool.mean("imu_only", metric, phase)
                claims.append(_claim(f"fused beats `imu_only` on {metric} where {phase} (test split)", _lower(a, b),
                                     f"{_fmt(a)} vs {_fmt(b)}"))
        for phase in ("hidden", "out_of_view"):
            for metric in ("mpjpe_mm", "te_cm"):
                a, b = pool.mean("robustcap", metric, phase), pool.mean("vision_only", metric, phase)
                claims.append(_claim(f"fused beats `vision_only` on {metric} where {phase} (test split)", _lower(a, b),
                                     f"{_fmt(a)} vs {_fmt(b)}"))
    reentry = parts.get("reentry")
    if reentry and "pool" in reentry:
        pool = _pool(reentry)
        a, b = pool.mean("robustcap", "te_cm", "reentry"), pool.mean("no_feedback_t3", "te_cm", "reentry")
        claims.append(_claim("after re-entry (2 s), `robustcap` TE below `no_feedback_t3`", _lower(a, b),
                             f"{_fmt(a)} vs {_fmt(b)} cm over {pool.reentries} re-entries"))
    unseen = parts.get("unseen")
    if unseen and "scenarios" in unseen:
        from scenarios.evaluate import Pool
        for name, data in unseen["scenarios"].items():
            pool = Pool.from_dict(data)
            a, b = _unseen_mean(pool, "robustcap", "mpjpe_mm"), _unseen_mean(pool, "no_feedback_p1", "mpjpe_mm")
            claims.append(_claim(f"`{name}`: `robustcap` keeps the pose better than `no_feedback_p1` (MPJPE unseen)",
                                 _lower(a, b), f"{_fmt(a)} vs {_fmt(b)} mm"))
    walk = parts.get("walk")
    walk_mpjpe = _pool(walk).mean("robustcap", "mpjpe_mm", "visible") if walk and "pool" in walk else None
    if walk_mpjpe is not None:
        claims.append(_claim("in-view MPJPE of `robustcap` on procedural walking under 60 mm", walk_mpjpe < 60,
                             f"{_fmt(walk_mpjpe)} mm"))
    bandai = parts.get("bandai")
    if bandai and "pool" in bandai and walk_mpjpe is not None:
        b = _pool(bandai).mean("robustcap", "mpjpe_mm", "visible")
        claims.append(_claim("Bandai clips in view within 1.5x of walking", None if b is None else b <= 1.5 * walk_mpjpe,
                             f"{_fmt(b)} mm = {_fmt(None if b is None else b / walk_mpjpe, 2)}x"))
    if test and "pool" in test:
        pool = _pool(test)
        for metric in ("mpjpe_mm", "te_cm"):
            for phase in ("partly_occluded", "hidden", "out_of_view"):
                r = pool.mean("robustcap", metric, phase)
                f1, f3 = pool.mean("no_feedback_p1", metric, phase), pool.mean("no_feedback_t3", metric, phase)
                nd = pool.mean("no_dual_coordinate", metric, phase)
                worst_fb = None if f1 is None or f3 is None else max(f1, f3)
                holds = None if None in (r, worst_fb, nd) else bool(_lower(worst_fb, nd) and _lower(r, worst_fb))
                claims.append(_claim(f"ablation order `no_dual_coordinate` > `no_feedback_*` > `robustcap`, {metric} "
                                     f"where {phase}", holds,
                                     f"{_fmt(nd)} > max({_fmt(f1)}, {_fmt(f3)}) > {_fmt(r)}"))
    speed = parts.get("speed")
    if speed and speed.get("rows"):
        row = next((r for r in speed["rows"] if r["variant"] == "robustcap"), None)
        if row:
            claims.append(_claim("`robustcap` (optimisation included) at >= 60 steps/s median on one thread",
                                 row["steps_per_s_median"] >= 60, f"{row['steps_per_s_median']} steps/s"))
    long = parts.get("long")
    if long and long.get("rows"):
        s = next((r for r in long["rows"] if r.get("summary") == "long_stream"), None)
        if s:
            ok = s["nonfinite_outputs"] == 0 and s["rss_growth_after_first_minute_mb"] < 50
            claims.append(_claim(f"a {s['minutes']:g}-minute stream: finite, bounded state, flat memory", ok,
                                 f"{s['nonfinite_outputs']} non-finite, largest LSTM cell value {s['max_abs_c']} (first minute {s['max_abs_c_first_minute']}), RSS "
                                 f"{s['rss_first_minute_mb']} -> {s['rss_last_minute_mb']} MB"))
    lines += ["## The comparisons of issue 9", "",
              f"A comparison \"A beats B\" holds when A's figure is lower than B's by more than {100 * MARGIN:.0f} %.", "",
              "| claim | figures | |", "|---|---|---|", *claims, "", WHY_NOT, ""]

    def section(title: str, part: dict | None, note: str, metrics=("mpjpe_mm", "te_cm", "pa_mpjpe_mm")):
        if not part:
            return []
        if "skipped" in part:
            return [f"## {title}", "", f"Skipped: {part['skipped']}.", ""]
        pool = _pool(part)
        out = [f"## {title}", "", note, "",
               f"{pool.sessions} sessions of `{part['spec']}` ({part['split']} split), computed at commit "
               f"`{part.get('commit', '?')}` in {part['wall_s']} s on "
               f"{part.get('workers', args.workers)} worker(s). Means per phase "
               "(frames of each phase on the first row).", ""]
        for metric in metrics:
            out += _phase_table(pool, part["estimators"], metric) + [""]
        return out

    lines += section("Test split of the training spec", test,
                     "examples/datasets/default.yaml's test split: the training distribution (random cameras, "
                     "subjects, occluders, light, sensor profiles, faults, leaving the view) with other seeds "
                     "and other motions.", ("mpjpe_mm", "te_cm", "pa_mpjpe_mm", "jitter_mps3"))
    lines += section("Walking, in view", walk, "Procedural walks with the default sensor profiles (xsens, MediaPipe-like).")
    lines += section("Bandai clips", bandai, "Real motion (Bandai Namco, CC BY-NC 4.0) under default.yaml's cameras and "
                     "subjects; never trained on.")
    lines += section("Re-entering the view", reentry, "A static camera, the person walks out of its picture for 2-5 s "
                     "and back in at another place; `reentry` is the 2 s after each re-entry.", ("te_cm", "mpjpe_mm"))
    if unseen and "scenarios" in unseen:
        from scenarios.evaluate import Pool
        lines += ["## Still while unseen", "",
                  f"The scenarios {', '.join(f'`{n}`' for n in unseen['scenarios'])}, each with "
                  f"{len(unseen['seeds'])} seeds (its pinned seed and the next ones): the person sits (bends) in view, then the "
                  "camera loses them; six IMUs alone cannot tell sitting from standing still.", ""]
        for name, data in unseen["scenarios"].items():
            pool = Pool.from_dict(data)
            lines += [f"### {name}", ""] + _phase_table(pool, unseen["estimators"], "mpjpe_mm") + [""]
    if speed and speed.get("rows"):
        lines += ["## Real time", "", f"`{speed['command']}`: a 10 s walk through each variant, one CPU thread, the "
                  "wall time of every step after a 1 s warm-up.", "",
                  "| variant | weights | median ms | p90 ms | steps/s (median) |", "|---|---|---|---|---|"]
        lines += [f"| `{r['variant']}` | {r['weights']} | {r['median_ms']} | {r['p90_ms']} | {r['steps_per_s_median']} |"
                  for r in speed["rows"]] + [""]
    if long and long.get("rows"):
        s = next((r for r in long["rows"] if r.get("summary") == "long_stream"), {})
        lines += ["## A 30-minute stream", "", f"`{long['command']}` ({long['wall_s']} s wall): "
                  + ", ".join(f"{k} {v}" for k, v in s.items() if k != "summary"), ""]
    return "\n".join(lines).rstrip() + "\n"


def _commit() -> str:
    return subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True).stdout.strip()


def main(argv=None) -> int:
    args = parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    try:
        if not args.render_only:
            for part in args.parts:
                if part in SESSION_PARTS:
                    data = run_session_part(part, args)
                elif part == "unseen":
                    data = run_unseen_part(args)
                elif part == "scenarios":
                    data = run_scenarios_part(args)
                else:
                    data = run_benchmark(part, args)
                data["workers"] = args.workers
                data["commit"] = _commit()
                write_text_atomic(args.out / f"{part}.json", json.dumps(data, indent=1))
                print(f"{part}: written {args.out / f'{part}.json'}", file=sys.stderr)
        parts = {p: json.loads((args.out / f"{p}.json").read_text()) for p in PARTS if (args.out / f"{p}.json").is_file()}
        parts["_meta"] = {"date": datetime.date.today().isoformat(), "commit": _commit(),
                          "machine": f"{os.cpu_count()} CPU cores, {platform.machine()}"}
        write_text_atomic(args.results, render(parts, args))
        print(f"written {args.results}", file=sys.stderr)
        if "scenarios" in parts:
            write_text_atomic(args.scenario_results, render_scenarios(parts["scenarios"], parts["_meta"]))
            print(f"written {args.scenario_results}", file=sys.stderr)
    except TestbedError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
