"""The regression suite: run scenarios with their pinned seeds, compare every score with a stored
baseline inside tolerance bands, and say what moved and by how much (docs/SWEEPS.md).

    result = run_suite(tag="ci")                  # one Ray task per scenario when > 1 core
    print(result.report())                        # what moved: metric, estimator, phase, old -> new
    sys.exit(0 if result.passed else 1)

A baseline (scenarios/baselines/NAME.json) is the `summarize` of one run: per estimator, every
metric's mean per phase, the re-entry recovery times, the frames per phase, and what the scenario
was (version, seed, a digest of its session spec) so that a baseline of another scenario is never
compared as if it were this one's. The same machine and seed give identical numbers (every draw is
seeded, each task runs single-threaded); the bands (`BANDS`) are for another machine's floating
point (other SIMD kernels in numpy, torch and MuJoCo), set near twice what was measured there.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import shutil
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from scenarios.metrics import ALL_PHASES, METRICS
from sim.atomic import write_text_atomic
from sim.errors import ConfigError

BASELINES_DIR = Path(__file__).resolve().parent / "baselines"
BASELINE_VERSION = 1
RECOVERY = "recovery_s"  # re-entry recovery time, compared like a metric in seconds
FRAMES = "frames"  # IMU frames per phase: the simulation itself, compared like a metric
MAX_LISTED = 40  # drifts listed per scenario in the report (all of them in to_dict)
_PACKAGES = ("numpy", "scipy", "mujoco", "torch", "mocap-testbed")


@dataclass(frozen=True)
class Band:
    """How far a value may move from its baseline: max(abs_floor, rel * |baseline|)."""

    rel: float
    abs_floor: float

    def width(self, baseline: float) -> float:
        return max(self.abs_floor, self.rel * abs(baseline))


# Bands by metric unit (docs/SWEEPS.md, "Tolerance bands"). The same machine and seed give the same
# numbers bit for bit; these bands are for another machine's floating point. Measured on the ci
# scenarios with numpy, torch and OpenBLAS forced to older instruction sets (as on a machine without
# AVX2/AVX-512), the largest changes were, relative (absolute): mm 9.4e-8 (5.6e-6 mm), cm 6.7e-7
# (2.6e-5 cm), m/s^3 1.3e-5 (0.030, vision_only jitter_mps3), cm/s 1.3e-6 (3.4e-5 cm/s); phase frame
# counts identical; no change used more than 0.44 of its band. rel is 2.3x the largest relative
# change of any metric; each floor is about 2-5x the largest absolute change in its unit; a recovery time (none in the ci scenarios) may move by one
# 60 Hz IMU frame.
BANDS: dict[str, Band] = {
    "mm": Band(3e-5, 1e-5),
    "cm": Band(3e-5, 1e-4),
    "m/s^3": Band(3e-5, 0.015),
    "cm/s": Band(3e-5, 1e-4),
    "s": Band(0.0, 0.02),
    "frames": Band(0.0, 0.0),
}


def unit_of(metric: str) -> str:
    """The unit whose band a metric is compared in."""
    if metric == RECOVERY:
        return "s"
    if metric == FRAMES:
        return "frames"
    if metric not in METRICS:
        raise ConfigError(f"metric '{metric}': not one of {', '.join([*METRICS, RECOVERY, FRAMES])}")
    return METRICS[metric]


def band_of(metric: str, bands: dict[str, Band] | None = None) -> Band:
    bands = BANDS if bands is None else bands
    unit = unit_of(metric)
    if unit not in bands:
        raise ConfigError(f"bands: no band for unit '{unit}' (metric '{metric}'); give one for each of "
                          f"{', '.join(sorted(set(METRICS.values()) | {'s', 'frames'}))}")
    return bands[unit]


# ---------------------------------------------------------------------------------- summaries

def spec_digest(scenario) -> str:
    """sha256 of what a scenario's numbers depend on: its session spec (a motion file by its name
    only, so a checkout elsewhere gives the same digest), version and estimators."""
    session = scenario.session.to_dict()
    motion = dict(session.get("motion") or {})
    if motion.get("file"):
        motion["file"] = Path(motion["file"]).name
    session["motion"] = motion
    text = json.dumps({"session": session, "version": scenario.version, "estimators": list(scenario.estimators)},
                      sort_keys=True, allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


def weights_digests() -> dict[str, str]:
    """sha256 (first 16 hex digits) of each trained weights file the estimators would load
    (estimator.robustcap.online.weights_path: $ROBUSTCAP_WEIGHTS_DIR or estimator/weights/):
    when scores move, was it the weights?"""
    from estimator.robustcap.online import WEIGHT_FILES, weights_path

    out = {}
    for variant in sorted(WEIGHT_FILES):
        path = weights_path(variant)
        if not path.is_file():
            continue
        h = hashlib.sha256()
        with open(path, "rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                h.update(block)
        out[path.name] = h.hexdigest()[:16]
    return out


def _versions() -> dict[str, str | None]:
    from sim.datasets.build import package_versions

    return package_versions(_PACKAGES)


def summarize(result) -> dict:
    """The baseline form of a `scenarios.runner.ScenarioResult`: plain JSON, no NaN (a phase without
    frames is absent, a re-entry never recovered from is null)."""
    scenario = result.scenario
    estimators: dict[str, dict] = {}
    frames: dict[str, int] = {}
    for name, run in result.runs.items():
        if run.scores is None:
            estimators[name] = {"error": run.error or "no scores", "metrics": {}, "recovery_s": [], "reentry_s": []}
            continue
        s = run.scores
        frames = frames or {p: int(n) for p, n in s.frames.items()}
        estimators[name] = {
            "error": None,
            "metrics": {m: {p: float(v) for p, v in s.values[m].items()} for m in METRICS if m in s.values},
            "recovery_s": [None if r is None else float(r) for r in s.recovery_s],
            "reentry_s": [float(t) for t in s.reentry_s]}
    verdicts = [{"criterion": c.label, "estimator": c.estimator, "metric": c.metric, "phase": c.phase,
                 "value": None if v is None or not math.isfinite(v) else float(v), "verdict": w}
                for c, v, w in result.verdicts]
    return {"scenario": scenario.name, "version": scenario.version, "seed": int(result.seed),
            "spec_digest": spec_digest(scenario), "frames": frames, "estimators": estimators,
            "verdicts": verdicts, "passed": bool(result.passed)}


def baseline_document(summary: dict) -> dict:
    """What a baseline file holds: the summary and what made it (no dates or commits, so that an
    unchanged rerun writes the same bytes)."""
    return {"baseline_version": BASELINE_VERSION, **summary,
            "made_with": {"packages": _versions(), "python": sys.version.split()[0], "weights": weights_digests()}}


# ---------------------------------------------------------------------------------- comparison

@dataclass(frozen=True)
class Drift:
    """One difference from the baseline. kind: "moved" (outside its band), "changed" (any change,
    for --update-baselines' diff), "appeared"/"vanished" (a phase, estimator or re-entry present in
    one only), "failed" (an estimator's run failed), "stale" (the baseline is of another version,
    seed or spec of the scenario)."""

    scenario: str
    kind: str
    estimator: str = ""
    metric: str = ""
    phase: str = ""
    baseline: float | None = None
    now: float | None = None
    band: float | None = None
    note: str = ""

    @property
    def delta(self) -> float | None:
        if self.baseline is None or self.now is None:
            return None
        return self.now - self.baseline

    def describe(self) -> str:
        where = " ".join(x for x in (self.estimator, f"{self.metric}@{self.phase}" if self.metric else "") if x)
        if self.kind in ("moved", "changed"):
            unit = unit_of(self.metric) if self.metric else ""
            ratio = self.delta / self.baseline if self.baseline else 0.0
            rel = "" if not self.baseline else (f", {ratio:+.1%}" if abs(ratio) >= 1e-3 else f", {ratio:+.1e} relative")
            band = f", band +-{self.band:.3g} {unit}" if self.band is not None else ""
            digits = 4
            if self.delta and self.baseline:  # enough digits that baseline and now differ on the page
                digits = min(15, max(4, 2 + math.ceil(-math.log10(abs(self.delta / self.baseline)))))
            return (f"{self.scenario}: {where}: {_num(self.baseline, digits)} -> {_num(self.now, digits)} {unit} "
                    f"(delta {self.delta:+.4g}{rel}{band})")
        text = f"{self.scenario}: {self.kind}" + (f": {where}" if where else "")
        if self.kind in ("appeared", "vanished") and self.metric:
            text += f" ({_num(self.baseline)} -> {_num(self.now)})"
        return text + (f": {self.note}" if self.note else "")


def _num(v: float | None, digits: int = 4) -> str:
    return "none" if v is None else f"{v:.{digits}g}"


def compare(result, baseline: dict, bands: dict[str, Band] | None = None) -> list[Drift]:
    """What moved from `baseline` (a baseline file's content) in `result` (a ScenarioResult or its
    `summarize`): every metric per estimator and phase, the recovery times and the frames per phase,
    outside `bands` (unit -> Band; default BANDS; all-zero bands list every change). Also a failed
    estimator run, an estimator, phase or re-entry present on one side only, and a baseline made for
    another version, seed or spec of the scenario."""
    now = result if isinstance(result, dict) else summarize(result)
    name = now["scenario"]
    drifts: list[Drift] = []
    for key in ("version", "seed", "spec_digest"):
        if baseline.get(key) != now.get(key):
            drifts.append(Drift(name, "stale", note=f"the baseline was made with {key} {_short(baseline.get(key))}, "
                                                   f"the scenario now has {_short(now.get(key))}; review, then "
                                                   f"rerun with --update-baselines"))
    kind_of = "changed" if bands is EXACT else "moved"

    def check(est: str, metric: str, phase: str, old, new) -> None:
        if old is None and new is None:
            return
        if old is None or new is None:
            drifts.append(Drift(name, "appeared" if old is None else "vanished", est, metric, phase, old, new))
            return
        width = band_of(metric, bands).width(old)
        if abs(new - old) > width:
            drifts.append(Drift(name, kind_of, est, metric, phase, float(old), float(new), width))

    old_frames, new_frames = baseline.get("frames", {}), now.get("frames", {})
    for phase in _ordered_phases(old_frames, new_frames):
        check("", FRAMES, phase, old_frames.get(phase), new_frames.get(phase))
    old_est, new_est = baseline.get("estimators", {}), now.get("estimators", {})
    for est in list(old_est) + [e for e in new_est if e not in old_est]:
        if est not in new_est or est not in old_est:
            drifts.append(Drift(name, "vanished" if est not in new_est else "appeared", est,
                                note="estimator not run now" if est not in new_est else "estimator not in the baseline"))
            continue
        old, new = old_est[est], new_est[est]
        if new.get("error"):
            drifts.append(Drift(name, "failed", est, note=new["error"]))
            continue
        if old.get("error"):
            drifts.append(Drift(name, "appeared", est, note=f"its run failed in the baseline ({old['error']}), runs now"))
            continue
        om, nm = old.get("metrics", {}), new.get("metrics", {})
        for metric in [m for m in METRICS if m in om or m in nm]:
            o, n = om.get(metric, {}), nm.get(metric, {})
            for phase in _ordered_phases(o, n):
                check(est, metric, phase, o.get(phase), n.get(phase))
        orec, nrec = old.get("recovery_s", []), new.get("recovery_s", [])
        if len(orec) != len(nrec):
            drifts.append(Drift(name, "appeared" if len(nrec) > len(orec) else "vanished", est, RECOVERY, "overall",
                                note=f"{len(orec)} re-entries in the baseline, {len(nrec)} now"))
        for k, (o, n) in enumerate(zip(orec, nrec)):
            check(est, RECOVERY, f"overall#{k + 1}" if len(orec) > 1 else "overall", o, n)
    return drifts


def _short(v) -> str:
    return f"{v[:12]}..." if isinstance(v, str) and len(v) > 16 else repr(v)


def _ordered_phases(*dicts: dict) -> list[str]:
    seen = {p for d in dicts for p in d}
    return [p for p in ALL_PHASES if p in seen] + sorted(seen - set(ALL_PHASES))


EXACT: dict[str, Band] = {unit: Band(0.0, 0.0) for unit in BANDS}  # every change: the diff of --update-baselines


# ---------------------------------------------------------------------------------- baselines on disk

def baseline_path(name: str, baselines_dir: Path | str = BASELINES_DIR) -> Path:
    return Path(baselines_dir) / f"{name}.json"


def load_baseline(path: Path) -> dict | None:
    """A baseline file's content; None when there is none. A file that is not a baseline: ConfigError."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        return None
    except OSError as exc:
        raise ConfigError(f"baseline '{path}': cannot be read ({exc})") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ConfigError(f"baseline '{path}': not valid JSON ({exc.msg} at line {exc.lineno}); "
                          f"remake it with --update-baselines") from None
    if not isinstance(data, dict) or data.get("baseline_version") != BASELINE_VERSION or "estimators" not in data:
        raise ConfigError(f"baseline '{path}': not a baseline of version {BASELINE_VERSION}; "
                          f"remake it with --update-baselines")
    return data


def write_baseline(summary: dict, baselines_dir: Path | str = BASELINES_DIR) -> Path:
    """Write NAME.json atomically (sorted keys, indented: reviewable in a diff)."""
    doc = baseline_document(summary)
    return write_text_atomic(baseline_path(summary["scenario"], baselines_dir),
                             json.dumps(doc, indent=1, sort_keys=True, allow_nan=False) + "\n")


# ---------------------------------------------------------------------------------- running

def cores() -> int:
    """CPU cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def error_text(exc: BaseException) -> str:
    message = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    return f"{type(exc).__name__}: {message}" if message else type(exc).__name__


def run_task(scenario, seed: int, estimators: Sequence[str] | None = None) -> dict:
    """One scenario run reduced to its summary, single-threaded (torch's intra-op threads set to 1
    for the run, as OMP_NUM_THREADS=1 does in the Ray workers), so that in-process and Ray runs of
    one seed give the same numbers. Never raises: {"summary": ..., "seconds": ..., "error": ...}."""
    import torch

    from scenarios.runner import run_scenario

    threads = torch.get_num_threads()
    t0 = time.perf_counter()
    try:
        torch.set_num_threads(1)
        result = run_scenario(scenario, estimators=list(estimators) if estimators else None, seed=seed)
        return {"summary": summarize(result), "seconds": time.perf_counter() - t0, "error": None}
    except Exception as exc:  # a scenario that cannot run is that scenario's failure, not the suite's
        return {"summary": None, "seconds": time.perf_counter() - t0, "error": error_text(exc)}
    finally:
        torch.set_num_threads(threads)


def parallel_map(fn: Callable, items: Sequence[tuple], workers: int | None = None, address: str | None = None,
                 progress: bool = False, desc: str = "") -> list:
    """[fn(*item) for item in items] for a `run_task`-like `fn` (a module-level function returning
    {"summary", "seconds", "error"}; a Ray worker that dies gives that form with the error), as Ray
    tasks (one CPU each, OMP_NUM_THREADS=1) when more than one core is there (or `address` names a
    cluster), else in this process. Ray is started the way
    sim.datasets.build starts it, in a short temporary folder of its own (its socket paths must stay
    under 107 bytes) that is removed afterwards; an instance already running in this process is used."""
    from tqdm import tqdm

    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ConfigError(f"workers={workers!r}: give a whole number >= 1, or None for every core")
    n_workers = cores() if workers is None else workers
    bar = tqdm(total=len(items), desc=desc, unit="run", disable=not progress, file=sys.stderr, dynamic_ncols=True)
    try:
        if address is None and (n_workers <= 1 or len(items) <= 1):
            out = []
            for item in items:
                out.append(fn(*item))
                bar.update(1)
            return out
        try:
            return _ray_map(fn, items, n_workers if workers is not None or address is None else None, address, bar)
        except _RayStartError as exc:
            if address is not None:
                raise ConfigError(f"--address {address}: cannot connect to Ray ({exc})") from None
            print(f"note: a local Ray instance could not start ({exc}); running in this process", file=sys.stderr)
            return [fn(*item) for item in items]
    finally:
        bar.close()


class _RayStartError(Exception):
    """Ray could not start or connect (the runs fall back to this process, or an --address fails)."""


def _ray_map(fn: Callable, items: Sequence[tuple], workers: int | None, address: str | None, bar) -> list:
    from sim.datasets.build import WORKER_ENV, start_ray

    ray_tmp = None
    old_tmp = os.environ.get("RAY_TMPDIR")
    if address is None and old_tmp is None:
        ray_tmp = tempfile.mkdtemp(prefix="rs", dir="/tmp" if os.path.isdir("/tmp") else None)
        os.environ["RAY_TMPDIR"] = ray_tmp
    try:
        try:
            ray, started = start_ray(workers, address)
        except Exception as exc:  # noqa: BLE001 - whatever stops Ray from starting
            raise _RayStartError(error_text(exc)) from exc
        try:
            remote = ray.remote(num_cpus=1, max_retries=0)(fn).options(runtime_env={"env_vars": dict(WORKER_ENV)})
            limit = workers if workers is not None else max(1, 2 * int(ray.cluster_resources().get("CPU", 1)))
            results: list = [None] * len(items)
            pending = list(range(len(items)))[::-1]
            in_flight: dict = {}
            while pending or in_flight:
                while pending and len(in_flight) < limit:
                    k = pending.pop()
                    in_flight[remote.remote(*items[k])] = k
                done, _ = ray.wait(list(in_flight), num_returns=1)
                k = in_flight.pop(done[0])
                try:
                    results[k] = ray.get(done[0])
                except ray.exceptions.RayError as exc:  # the worker died (memory, a signal)
                    results[k] = {"summary": None, "seconds": 0.0,
                                  "error": error_text(getattr(exc, "cause", None) or exc)}
                bar.update(1)
            return results
        finally:
            if started:
                ray.shutdown()
    finally:
        if ray_tmp is not None:
            os.environ.pop("RAY_TMPDIR", None)
            shutil.rmtree(ray_tmp, ignore_errors=True)


@dataclass
class ScenarioOutcome:
    """One scenario of the suite. status: "ok" (inside every band), "drift" (something moved),
    "no baseline", "error" (the run failed), "skipped" (its clips are absent), "updated"."""

    name: str
    seed: int | None
    status: str
    drifts: list[Drift] = field(default_factory=list)
    summary: dict | None = None
    note: str = ""
    seconds: float = 0.0
    path: Path | None = None  # the baseline file


@dataclass
class SuiteResult:
    outcomes: list[ScenarioOutcome]
    wall_s: float
    workers: int
    updated: bool = False

    @property
    def passed(self) -> bool:
        return all(o.status in ("ok", "skipped", "updated") for o in self.outcomes)

    def report(self) -> str:
        """A line per scenario, then every drift, one a line."""
        lines = []
        width = max([len(o.name) for o in self.outcomes] + [8])
        for o in self.outcomes:
            seed = "-" if o.seed is None else str(o.seed)
            crit = ""
            if o.summary:
                counts = {}
                for v in o.summary["verdicts"]:
                    counts[v["verdict"]] = counts.get(v["verdict"], 0) + 1
                crit = "  criteria " + ", ".join(f"{n} {w}" for w, n in sorted(counts.items())) if counts else ""
            note = f"  {o.note}" if o.note else ""
            lines.append(f"{o.name.ljust(width)}  seed {seed:>4}  {o.status:<11} {o.seconds:6.1f} s{crit}{note}")
        moved = [d for o in self.outcomes for d in o.drifts]
        if moved:
            lines.append("")
            exact = self.updated or any(d.kind == "changed" for d in moved)
            lines.append("changed since the baseline:" if exact else "moved outside the bands:")
            for o in self.outcomes:
                lines.extend(f"  {d.describe()}" for d in o.drifts[:MAX_LISTED])
                if len(o.drifts) > MAX_LISTED:
                    lines.append(f"  {o.name}: ... and {len(o.drifts) - MAX_LISTED} more (--json FILE lists them all)")
        bad = [o for o in self.outcomes if o.status not in ("ok", "skipped", "updated")]
        lines.append("")
        lines.append(f"{len(self.outcomes)} scenarios, {sum(o.status == 'skipped' for o in self.outcomes)} skipped, "
                     f"{len(bad)} failing; {self.wall_s:.1f} s on {self.workers} worker(s)")
        if any(o.status == "no baseline" for o in self.outcomes):
            lines.append("no baseline for some scenarios: run scripts/run_suite.py with --update-baselines "
                         "(and the same --tag/--names), review the files and commit them")
        return "\n".join(lines)

    def to_dict(self) -> dict:
        return {"passed": self.passed, "wall_s": self.wall_s, "workers": self.workers,
                "outcomes": [{"name": o.name, "seed": o.seed, "status": o.status, "note": o.note,
                              "seconds": o.seconds, "drifts": [dataclasses.asdict(d) for d in o.drifts]}
                             for o in self.outcomes]}


def select(tag: str | None = "ci", names: Sequence[str] | None = None) -> list:
    """The scenarios of the suite: `names` (built-in names or scenario files) or those tagged `tag`."""
    from scenarios import registry

    if names:
        return [registry.get(n) for n in names]
    chosen = registry.names(tag)
    if not chosen:
        raise ConfigError(f"tag '{tag}': no scenario has it; tags in use: "
                          f"{', '.join(sorted({t for n in registry.names() for t in registry.get(n).tags}))}")
    return [registry.get(n) for n in chosen]


def run_suite(tag: str | None = "ci", names: Sequence[str] | None = None, workers: int | None = None,
              baselines_dir: Path = BASELINES_DIR, *, update_baselines: bool = False, address: str | None = None,
              bands: dict[str, Band] | None = None, progress: bool = False) -> SuiteResult:
    """Run the chosen scenarios with their pinned seeds (scenario.session.seed) and compare each
    with its baseline; `update_baselines`: write the baselines instead (each outcome's drifts are
    then every change from the old file: the diff). Bad names or tags: ConfigError before anything runs."""
    t0 = time.perf_counter()
    scenarios = select(tag, names)
    seen: set[str] = set()
    for sc in scenarios:
        if sc.name in seen:
            raise ConfigError(f"scenario '{sc.name}' is named twice; each has one baseline file")
        seen.add(sc.name)
    outcomes: dict[str, ScenarioOutcome] = {}
    todo = []
    for sc in scenarios:
        if not sc.available():
            missing = sc.missing() if hasattr(sc, "missing") else list(sc.requires)
            outcomes[sc.name] = ScenarioOutcome(sc.name, None, "skipped",
                                                note=f"its clips are absent ({', '.join(map(str, missing))})")
        else:
            todo.append(sc)
    baselines = {sc.name: load_baseline(baseline_path(sc.name, baselines_dir)) for sc in todo}
    if update_baselines:  # a folder that cannot be written is said now, not after the runs
        from scenarios.report import check_out_dir

        check_out_dir(baselines_dir)
    n_workers = cores() if workers is None else workers
    results = parallel_map(run_task, [(sc, int(sc.session.seed), None) for sc in todo], workers, address,
                           progress, desc="suite")
    for sc, res in zip(todo, results):
        seed, path = int(sc.session.seed), baseline_path(sc.name, baselines_dir)
        out = ScenarioOutcome(sc.name, seed, "ok", summary=res["summary"], seconds=res["seconds"], path=path)
        old = baselines[sc.name]
        if res["error"]:
            out.status, out.note = "error", res["error"]
        elif update_baselines:
            if old is not None:
                out.drifts = compare(res["summary"], old, EXACT)
            write_baseline(res["summary"], baselines_dir)
            out.status = "updated"
            out.note = "new baseline" if old is None else (f"{len(out.drifts)} values changed" if out.drifts
                                                           else "unchanged")
        elif old is None:
            out.status = "no baseline"
            out.note = f"no {path}: run with --update-baselines"
        else:
            out.drifts = compare(res["summary"], old, bands)
            failed_runs = [d for d in out.drifts if d.kind == "failed"]
            if out.drifts:
                out.status = "drift"
                out.note = f"{len(out.drifts)} moved" + (f", {len(failed_runs)} estimator run(s) failed"
                                                         if failed_runs else "")
                changed = sorted(k for k, v in weights_digests().items()
                                 if old.get("made_with", {}).get("weights", {}).get(k) not in (None, v))
                if changed:
                    out.note += f"; weights changed since the baseline: {', '.join(changed)}"
        outcomes[sc.name] = out
    return SuiteResult([outcomes[sc.name] for sc in scenarios], time.perf_counter() - t0, n_workers,
                       update_baselines)
