"""Robustness sweeps: one scenario over a grid of one or two parameters of its session, a few seeds
per grid point, on Ray, so that a plot shows how each estimator's error grows with a fault's
severity (docs/SWEEPS.md).

    grid = parse_grid(["gyro_bias_dps=0,0.5,2"])           # an alias, or a dotted session key
    result = run_sweep(registry.get("long_out_of_view"), grid, seeds=2, estimators=["imu_only"])
    print(result.table())                                    # mean [min..max] over seeds
    result.write("out/sweep")                                # sweep.json, sweep.csv, METRIC.png

A parameter is a dotted key into the session spec (`Scenario.with_params`: "imu.gyro_bias_dps",
"faults.0.duration_s", "scene.cameras.0.latency_s") or one of ALIASES, which names the fault
families of the issue and says which session keys it sets. Seed i of a grid point is the
scenario's pinned session seed + i (sensor-side draws; the motion keeps its own seed), so the
same sweep gives the same numbers, and point (v, seed) is the scenario run that
`scripts/run_scenario.py NAME --seed SEED` would make with the same parameter.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import itertools
import json
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from scenarios.metrics import ALL_PHASES, METRICS
from scenarios.suite import RECOVERY, parallel_map, run_task
from sim.atomic import atomic_path, write_text_atomic
from sim.errors import ConfigError

MAX_PARAMS = 2
# Metrics plotted and tabulated (the *_gt ones are the truth's own, the same for every estimator:
# they stay in sweep.json and the CSV).
PLOTTED = tuple(m for m in METRICS if not m.endswith("_gt_mps3") and not m.endswith("_gt_cmps"))


@dataclass(frozen=True)
class Alias:
    """A named sweep parameter: the fault family it stands for, its unit, and the session keys
    (dotted, `Scenario.with_params`) that a value is written to in a given scenario."""

    name: str
    family: str
    unit: str
    doc: str
    keys: Callable  # (scenario) -> list of dotted keys
    prepare: Callable | None = None  # (scenario) -> scenario with the keys made settable


def _fault_keys(kinds: tuple[str, ...], alias: str) -> Callable:
    def keys(scenario) -> list[str]:
        for k, fault in enumerate(scenario.session.faults):
            if fault.kind in kinds:
                return [f"faults.{k}.duration_s"]
        raise ConfigError(f"--param {alias}: scenario '{scenario.name}' has no fault of kind "
                          f"{' or '.join(kinds)} whose duration_s it could set; give a dotted key "
                          f"(e.g. faults.0.duration_s) or another scenario")
    return keys


def _with_scene(scenario):
    """The scenario with its default side-on scene written out (its camera can then be set)."""
    if scenario.session.scene is not None:
        return scenario
    from sim.capture.session import default_scene

    motion = scenario.session.motion.build(scenario.session.body)
    return dataclasses.replace(scenario, session=dataclasses.replace(scenario.session, scene=default_scene(motion)))


ALIASES: dict[str, Alias] = {a.name: a for a in (
    Alias("straps_deg", "strap misalignment", "deg",
          "every strap turned this far about its limb (Scenario.with_params' shorthand: straps[i].around_deg "
          "of all six; replaces the scenario's straps, random ones included)", lambda s: ["straps_deg"]),
    Alias("gyro_bias_dps", "gyro bias", "deg/s",
          "the IMU profile's turn-on gyro bias, 1-sigma per axis, drawn per sensor from the seed",
          lambda s: ["imu.gyro_bias_dps"]),
    Alias("occlusion_s", "occlusion duration", "s",
          "duration_s of the scenario's first occluder (moving panel) or detection_loss fault",
          _fault_keys(("occluder", "detection_loss"), "occlusion_s")),
    Alias("unseen_s", "time unseen", "s",
          "duration_s of the scenario's first camera_off fault (no frames at all)",
          _fault_keys(("camera_off",), "unseen_s")),
    Alias("detector_jitter", "detector jitter", "fraction of the person's image height",
          "the detector profile's 1-sigma keypoint noise, jitter_frac (mediapipe: 0.0166)",
          lambda s: ["detector.jitter_frac"]),
    Alias("calibration_error_deg", "calibration error", "deg",
          "the IMU-global-to-camera calibration error, 1-sigma per axis, drawn from the seed",
          lambda s: ["imu.calibration_error_deg"]),
    Alias("latency_s", "camera latency", "s",
          "the camera's delivery latency (scene.cameras.0.latency_s; a default scene is written out first)",
          lambda s: ["scene.cameras.0.latency_s"], _with_scene),
)}


# ---------------------------------------------------------------------------------- the grid

def _split_values(text: str) -> list[str]:
    """'0,0.5,[1, 0, 0]' -> ['0', '0.5', '[1, 0, 0]']: commas inside brackets stay."""
    out, depth, cur = [], 0, []
    for ch in text:
        if ch in "[{(":
            depth += 1
        elif ch in "]})":
            depth -= 1
        if ch == "," and depth == 0:
            out.append("".join(cur).strip())
            cur = []
        else:
            cur.append(ch)
    out.append("".join(cur).strip())
    return out


def parse_value(text: str):
    """A command-line value as YAML ("0.5" -> 0.5, "[1, 0, 0]" -> a list, "left" -> "left")."""
    import yaml

    try:
        return yaml.safe_load(text)
    except yaml.YAMLError:
        return text


def parse_param(text: str) -> tuple[str, list]:
    """'KEY=V1,V2,...' -> (KEY, [values]); ConfigError naming the param when malformed."""
    if not isinstance(text, str) or "=" not in text:
        raise ConfigError(f"--param {text!r}: write KEY=V1,V2,... (e.g. gyro_bias_dps=0,0.5,2)")
    key, _, values = text.partition("=")
    key = key.strip()
    if not key:
        raise ConfigError(f"--param {text!r}: the key before '=' is empty")
    items = _split_values(values)
    if not values.strip() or any(not v for v in items):
        raise ConfigError(f"--param {key}: give comma-separated values after '=', none empty (got {values!r})")
    parsed = [parse_value(v) for v in items]
    if len({json.dumps(v, sort_keys=True, default=str) for v in parsed}) != len(parsed):
        raise ConfigError(f"--param {key}: a value is given twice ({values})")
    return key, parsed


def parse_grid(params: Sequence[str]) -> dict[str, list]:
    """The grid of `--param` texts (one or two, distinct keys)."""
    grid: dict[str, list] = {}
    for text in params:
        key, values = parse_param(text)
        if key in grid:
            raise ConfigError(f"--param {key}: given twice; give its values in one --param")
        grid[key] = values
    check_grid_shape(grid)
    return grid


def check_grid_shape(grid: dict) -> None:
    if not isinstance(grid, dict) or not grid:
        raise ConfigError("sweep: give one or two parameters (--param KEY=V1,V2,...)")
    if len(grid) > MAX_PARAMS:
        raise ConfigError(f"sweep: {len(grid)} parameters ({', '.join(grid)}); a sweep takes one or two")
    for key, values in grid.items():
        if not isinstance(key, str) or not key:
            raise ConfigError(f"sweep: parameter key {key!r} must be a dotted session key or an alias")
        if not isinstance(values, (list, tuple)) or not values:
            raise ConfigError(f"--param {key}: give a non-empty list of values")


def assignments(scenario, key: str, value) -> tuple[object, dict]:
    """(scenario made ready, {dotted key: value}) for one parameter value: an alias expanded to its keys."""
    alias = ALIASES.get(key)
    if alias is None:
        return scenario, {key: value}
    if alias.prepare is not None:
        scenario = alias.prepare(scenario)
    return scenario, {k: value for k in alias.keys(scenario)}


def point_scenario(scenario, point: dict):
    """The scenario at one grid point {key: value}; ConfigError naming the --param on a bad key or value."""
    merged: dict = {}
    for key, value in point.items():
        scenario, assign = assignments(scenario, key, value)
        merged.update(assign)
    try:
        return scenario.with_params(merged)
    except ConfigError as exc:
        text = ", ".join(f"{k}={v!r}" for k, v in point.items())
        raise ConfigError(f"--param {text}: {exc}") from None


def apply_settings(scenario, settings: Sequence[str]):
    """The scenario with fixed `--set KEY=VALUE` settings (dotted keys or aliases, one value each,
    read as YAML: `motion.end_s=8`, `faults.0={kind: camera_off, start_s: 2, duration_s: 3}`),
    applied before the grid; ConfigError naming the setting."""
    point: dict = {}
    for text in settings:
        if not isinstance(text, str) or "=" not in text or not text.partition("=")[0].strip():
            raise ConfigError(f"--set {text!r}: write KEY=VALUE (e.g. motion.end_s=8)")
        key, _, value = text.partition("=")
        key = key.strip()
        if key in point:
            raise ConfigError(f"--set {key}: given twice")
        point[key] = parse_value(value.strip())
    if not point:
        return scenario
    try:
        return point_scenario(scenario, point)
    except ConfigError as exc:
        raise ConfigError(str(exc).replace("--param ", "--set ", 1)) from None


def grid_points(grid: dict[str, list]) -> list[dict]:
    keys = list(grid)
    return [dict(zip(keys, combo)) for combo in itertools.product(*(grid[k] for k in keys))]


# ---------------------------------------------------------------------------------- results

@dataclass
class SweepResult:
    """Every run of a sweep: `rows`, one per grid point and seed, in grid order then seed order:
    {"params": {key: value}, "seed": n, "summary": scenarios.suite.summarize(...) or None,
    "error": text or None, "seconds": s}."""

    scenario: str
    grid: dict[str, list]
    seeds: list[int]
    estimators: list[str]
    rows: list[dict]
    wall_s: float
    workers: int
    units: dict[str, str] = dataclasses.field(default_factory=dict)  # key -> unit (aliases)
    settings: list[str] = dataclasses.field(default_factory=list)  # the fixed --set texts, applied first
    paths: dict[str, Path] = dataclasses.field(default_factory=dict)  # what `write` wrote (run_sweep's out_dir)

    @property
    def keys(self) -> list[str]:
        return list(self.grid)

    def phases(self) -> list[str]:
        """Phases with a value in any run, in ALL_PHASES order."""
        seen = {p for r in self.rows if r["summary"] for e in r["summary"]["estimators"].values()
                for m in e["metrics"].values() for p in m}
        return [p for p in ALL_PHASES if p in seen]

    def value(self, row: dict, estimator: str, metric: str, phase: str = "overall") -> float | None:
        """One run's value (None: failed run, absent phase; recovery_s: the longest re-entry
        recovery, inf when one never recovered, None without a re-entry)."""
        if not row["summary"]:
            return None
        est = row["summary"]["estimators"].get(estimator)
        if not est or est.get("error"):
            return None
        if metric == RECOVERY:
            rec = est.get("recovery_s", [])
            if not rec:
                return None
            return math.inf if any(r is None for r in rec) else max(rec)
        return est["metrics"].get(metric, {}).get(phase)

    def table_rows(self) -> list[dict]:
        """The CSV's rows: one per grid point, seed and estimator, a column per metric@phase (and
        recovery_s, the longest re-entry recovery; 'inf' never recovered), plus the run's error."""
        phases = self.phases()
        out = []
        for r in self.rows:
            for est in self.estimators:
                row = {**{k: _cell(v) for k, v in r["params"].items()}, "seed": r["seed"], "estimator": est}
                e = r["summary"]["estimators"].get(est) if r["summary"] else None
                row["error"] = r["error"] or (e.get("error") if e else "not run") or ""
                for m in METRICS:
                    for p in phases:
                        v = self.value(r, est, m, p)
                        row[f"{m}@{p}"] = "" if v is None else v
                rec = self.value(r, est, RECOVERY)
                row[RECOVERY] = "" if rec is None else rec
                out.append(row)
        return out

    def csv(self) -> str:
        rows = self.table_rows()
        buf = io.StringIO()
        fields = list(rows[0]) if rows else [*self.keys, "seed", "estimator", "error"]
        writer = csv.DictWriter(buf, fieldnames=fields, lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)
        return buf.getvalue()

    def spread(self, estimator: str, metric: str, phase: str, point: dict) -> tuple[float, float, float, int] | None:
        """(mean, min, max, n) over the seeds of one grid point; None when no run has a value."""
        vals = [self.value(r, estimator, metric, phase) for r in self.rows if r["params"] == point]
        vals = [v for v in vals if v is not None]
        if not vals:
            return None
        return sum(vals) / len(vals), min(vals), max(vals), len(vals)

    def table(self, metrics: Sequence[str] = ("mpjpe_mm", "te_cm"), phases: Sequence[str] | None = None) -> str:
        """Text table: a row per grid point and estimator, a column per metric@phase: mean over the
        seeds with [min..max] when there are several."""
        phases = [p for p in (phases or self.default_phases()) if p in self.phases()]
        cols = [f"{m}@{p}" for m in metrics for p in phases]
        if any(self.value(r, e, RECOVERY) is not None for r in self.rows for e in self.estimators):
            cols.append(RECOVERY)
        head = [*self.keys, "estimator", *cols]
        body = []
        for point in grid_points(self.grid):
            for est in self.estimators:
                cells = [_cell(point[k]) for k in self.keys] + [est]
                for col in cols:
                    m, _, p = col.partition("@")
                    s = self.spread(est, m, p or "overall", point)
                    cells.append("-" if s is None else _spread_text(*s))
                body.append([str(c) for c in cells])
        widths = [max(len(r[i]) for r in [head] + body) for i in range(len(head))]
        lines = ["  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip() for r in [head] + body]
        failed = [r for r in self.rows if r["error"]]
        failed_runs = [(r, e) for r in self.rows if r["summary"] for e, v in r["summary"]["estimators"].items()
                       if v.get("error")]
        for r in failed:
            lines.append(f"failed: {r['params']} seed {r['seed']}: {r['error']}")
        for r, e in failed_runs:
            lines.append(f"failed run: {e} at {r['params']} seed {r['seed']}: "
                         f"{r['summary']['estimators'][e]['error']}")
        return "\n".join(lines)

    def default_phases(self) -> list[str]:
        """overall, then the phases the scenario's criteria name (those present)."""
        crit = []
        for r in self.rows:
            if r["summary"]:
                for v in r["summary"]["verdicts"]:
                    if v["phase"] not in crit:
                        crit.append(v["phase"])
                break
        present = self.phases()
        return [p for p in ["overall"] + [c for c in crit if c != "overall"] if p in present]

    def to_dict(self) -> dict:
        return {"scenario": self.scenario, "settings": self.settings, "grid": self.grid, "units": self.units,
                "seeds": self.seeds,
                "estimators": self.estimators, "wall_s": self.wall_s, "workers": self.workers, "rows": self.rows}

    def write(self, out_dir: str | Path, metrics: Sequence[str] = PLOTTED,
              phases: Sequence[str] | None = None) -> dict[str, Path]:
        """sweep.json, sweep.csv and one PNG per metric (a panel per phase: `phases`, default
        overall then every phase that occurred) into `out_dir`, each written atomically; the folder
        is made if missing."""
        from scenarios.report import check_out_dir

        out_dir = check_out_dir(out_dir)
        paths = {"json": write_text_atomic(out_dir / "sweep.json",
                                           json.dumps(_jsonable(self.to_dict()), indent=1, allow_nan=False) + "\n"),
                 "csv": write_text_atomic(out_dir / "sweep.csv", self.csv())}
        present = self.phases()
        phases = [p for p in (phases or ["overall"] + [q for q in present if q != "overall"]) if p in present]
        plotted = list(metrics)
        if any(self.value(r, e, RECOVERY) is not None for r in self.rows for e in self.estimators):
            plotted.append(RECOVERY)
        for metric in plotted:
            path = self.plot(metric, out_dir / f"{metric}.png", phases if metric != RECOVERY else ["overall"])
            if path is not None:
                paths[metric] = path
        return paths

    def plot(self, metric: str, path: Path, phases: Sequence[str]) -> Path | None:
        """`metric` against the first parameter, one panel per phase, a line per estimator (and
        per value of the second parameter), the band between the seeds' min and max shaded."""
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        key = self.keys[0]
        xs = self.grid[key]
        numeric = all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in xs)
        xpos = [float(x) for x in xs] if numeric else list(range(len(xs)))
        others = [{}] if len(self.keys) == 1 else [{self.keys[1]: v} for v in self.grid[self.keys[1]]]
        if not phases:
            return None
        ncols = min(3, len(phases))
        nrows = -(-len(phases) // ncols)
        fig, grid_axes = plt.subplots(nrows, ncols, figsize=(4.2 * ncols, 3.2 * nrows + 0.4), squeeze=False)
        flat = list(grid_axes.ravel())
        for ax in flat[len(phases):]:
            ax.set_visible(False)
        axes = [flat[:len(phases)]]
        styles = ["-", "--", ":", "-."]
        any_line = False
        for ax, phase in zip(axes[0], phases):
            for ei, est in enumerate(self.estimators):
                for oi, other in enumerate(others):
                    stats = [self.spread(est, metric, phase, {key: x, **other}) for x in xs]
                    pts = [(xp, s) for xp, s in zip(xpos, stats) if s is not None and math.isfinite(s[0])]
                    if not pts:
                        continue
                    any_line = True
                    label = est + (f", {self.keys[1]}={_cell(other[self.keys[1]])}" if other else "")
                    color = f"C{ei}"
                    ax.plot([p for p, _ in pts], [s[0] for _, s in pts], styles[oi % len(styles)], marker="o",
                            color=color, label=label)
                    if any(s[3] > 1 for _, s in pts):
                        ax.fill_between([p for p, _ in pts], [s[1] for _, s in pts], [s[2] for _, s in pts],
                                        color=color, alpha=0.15, linewidth=0)
            ax.set_title(phase)
            ax.set_xlabel(key + (f" ({self.units[key]})" if key in self.units else ""))
            if not numeric:
                ax.set_xticks(xpos, [str(_cell(x)) for x in xs])
            ax.grid(alpha=0.3)
        unit = "s" if metric == RECOVERY else METRICS.get(metric, "")
        for ax in axes[0][::ncols]:
            ax.set_ylabel(f"{metric} ({unit})")
        if not any_line:
            plt.close(fig)
            return None
        axes[0][-1].legend(fontsize=7)
        n = len(self.seeds)
        fig.suptitle(f"{self.scenario}: {metric}, mean of {n} seed{'s' if n > 1 else ''}"
                     + (" (shaded: min..max)" if n > 1 else ""), fontsize=9)
        fig.tight_layout()
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=110, format="png")
        plt.close(fig)
        return path


def _cell(v):
    return json.dumps(v) if isinstance(v, (list, dict)) else v


def _spread_text(mean: float, lo: float, hi: float, n: int) -> str:
    if math.isinf(mean):
        return "never"
    text = f"{mean:.1f}" if abs(mean) >= 10 else f"{mean:.2f}"
    if n > 1:
        text += f" [{lo:.1f}..{hi:.1f}]" if abs(hi) >= 10 else f" [{lo:.2f}..{hi:.2f}]"
    return text


def _jsonable(obj):
    """inf (a re-entry never recovered from, in a max) as null; everything else as it is."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    return obj


# ---------------------------------------------------------------------------------- running

def run_sweep(scenario, grid: dict[str, list], seeds: int = 1, estimators: Sequence[str] | None = None,
              workers: int | None = None, *, settings: Sequence[str] = (), address: str | None = None,
              out_dir: str | Path | None = None, progress: bool = False) -> SweepResult:
    """Run `scenario` at every point of `grid` ({key: [values]}, one or two keys) with `seeds`
    seeds each (the pinned seed + 0..seeds-1), as Ray tasks when more than one core is there;
    `settings`: fixed "KEY=VALUE" texts applied first (`apply_settings`). Every key, value and
    estimator is checked before anything runs (ConfigError naming the --param or --set), and so is
    `out_dir` (a folder this process can write): the result is written there (`SweepResult.write`)."""
    import estimator as estimator_registry

    check_grid_shape(grid)
    scenario = apply_settings(scenario, settings)
    if isinstance(seeds, bool) or not isinstance(seeds, int) or seeds < 1:
        raise ConfigError(f"--seeds {seeds!r}: give a whole number >= 1")
    names = list(scenario.estimators if not estimators else estimators)
    known = estimator_registry.names()
    for name in names:
        if name not in known:
            raise ConfigError(f"--estimator {name}: unknown; estimators: {', '.join(known)}")
    for key, values in grid.items():  # each value alone first, so the error names the one at fault
        for value in values:
            point_scenario(scenario, {key: value})
    points = grid_points(grid)
    scenarios = [point_scenario(scenario, p) for p in points]
    base = int(scenario.session.seed)
    seed_list = [base + i for i in range(seeds)]
    items = [(sc, s, tuple(names)) for sc in scenarios for s in seed_list]
    if out_dir is not None:
        from scenarios.report import check_out_dir

        check_out_dir(out_dir)
    t0 = time.perf_counter()
    from scenarios.suite import cores

    results = parallel_map(run_task, items, workers, address, progress, desc=f"sweep {scenario.name}")
    rows = []
    for (point, seed), res in zip(itertools.product(points, seed_list), results):
        rows.append({"params": point, "seed": seed, "summary": res["summary"], "error": res["error"],
                     "seconds": res["seconds"]})
    units = {k: ALIASES[k].unit for k in grid if k in ALIASES}
    result = SweepResult(scenario.name, {k: list(v) for k, v in grid.items()}, seed_list, names, rows,
                         time.perf_counter() - t0, cores() if workers is None else workers, units, list(settings))
    if out_dir is not None:
        result.paths = result.write(out_dir)
    return result
