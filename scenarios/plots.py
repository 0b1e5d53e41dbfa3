"""Error-over-time plots of a scenario run: one panel per metric, one line per estimator, the camera
phases shaded behind them and the re-entries into the view marked, so that a reader sees at once
where an estimate went wrong and what the camera could see then.

Drawn with matplotlib's Agg canvas on a `Figure` made here (never pyplot: no display, no global
figure state, safe in Ray workers and threads) and written as PNG through `sim.atomic.atomic_path`,
so a reader never sees a half-written image.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import PolyCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from scenarios.metrics import METRICS, NO_EXPOSURE, FrameErrors, reentries
from sim.atomic import atomic_path
from sim.errors import ConfigError
from sim.sensors.labels import PHASES

# Figure geometry: the PNG is exactly (PLOT_WIDTH_IN x height) * PLOT_DPI pixels, height growing with
# the number of panels (no tight bounding box, so the size is known in advance).
PLOT_DPI = 100
PLOT_WIDTH_IN = 10.0
PANEL_HEIGHT_IN = 2.4
LEGEND_HEIGHT_IN = 1.0
# Shading of each camera phase (PHASES order), light enough that the error lines stay readable.
PHASE_COLOURS = {"visible": "#b9e4b0", "partly_occluded": "#f3e39a", "hidden": "#f2b38a",
                 "out_of_view": "#c8c8c8", "dark": "#a9a6d6"}
PHASE_ALPHA = 0.55
REENTRY_COLOUR = "#444444"


def check_output_path(path: str | os.PathLike, suffix: str, what: str) -> Path:
    """`path` as a Path if a `what` file (of type `suffix`) can be written there: the suffix is
    right, the path is not a folder, and its nearest existing ancestor is a writable folder (the
    missing folders are made when the file is written). One ConfigError naming the path and the
    problem otherwise, before any work is done and without touching the file system."""
    if not isinstance(path, (str, os.PathLike)):
        raise ConfigError(f"{what}: path={path!r} must be a file path (str or Path)")
    path = Path(path)
    if path.suffix.lower() != suffix:
        raise ConfigError(f"{path}: the {what} is written as {suffix}, not '{path.suffix or '(no suffix)'}'")
    if path.is_dir():
        raise ConfigError(f"{path}: is a folder; give a file path for the {what}")
    ancestor = path.absolute().parent
    while not ancestor.exists() and ancestor != ancestor.parent:
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise ConfigError(f"{path}: cannot make the folder for the {what}: {ancestor} is a file")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise ConfigError(f"{path}: cannot write the {what}: the folder {ancestor} is not writable")
    return path


def phase_runs(phase: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Run-length form of a per-frame phase array: (start index, end index (exclusive), phase) of
    each maximal run of equal codes, in order."""
    phase = np.asarray(phase)
    if phase.size == 0:
        empty = np.zeros(0, np.int64)
        return empty, empty, empty
    change = np.flatnonzero(phase[1:] != phase[:-1]) + 1
    starts = np.concatenate([[0], change])
    ends = np.concatenate([change, [phase.size]])
    return starts, ends, phase[starts].astype(np.int64)


def _phase_spans(time_s: np.ndarray, phase: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rectangles (N, 4, 2) in (data x, axes y) coordinates, one per run of a labelled phase, and
    their phase codes (N,). A run covers its frames up to the next run's first frame (the last
    run ends at the last frame), so adjacent spans meet without gaps; NO_EXPOSURE runs are left
    unshaded."""
    starts, ends, codes = phase_runs(phase)
    keep = codes != NO_EXPOSURE
    starts, ends, codes = starts[keep], ends[keep], codes[keep]
    x0 = time_s[starts]
    x1 = time_s[np.minimum(ends, len(time_s) - 1)]
    zeros, ones = np.zeros_like(x0), np.ones_like(x0)
    rects = np.stack([np.stack([x0, zeros], -1), np.stack([x0, ones], -1),
                      np.stack([x1, ones], -1), np.stack([x1, zeros], -1)], axis=1)
    return rects, codes


def _check_inputs(time_s, phase, errors, metrics, path: Path) -> tuple[np.ndarray, np.ndarray]:
    try:
        time_s = np.asarray(time_s, float)
        phase = np.asarray(phase)
    except (TypeError, ValueError):
        raise ConfigError(f"{path}: time_s and phase must be numeric arrays") from None
    if time_s.ndim != 1 or len(time_s) < 2 or not np.isfinite(time_s).all() or np.any(np.diff(time_s) <= 0):
        raise ConfigError(f"{path}: time_s must be (T,) finite, strictly increasing times with T >= 2 "
                          f"(got shape {time_s.shape})")
    if phase.shape != time_s.shape or not np.issubdtype(phase.dtype, np.integer):
        raise ConfigError(f"{path}: phase must be (T,) = {time_s.shape} integer codes "
                          f"(scenarios.metrics.imu_phases), got {phase.shape} {phase.dtype}")
    bad = (phase != NO_EXPOSURE) & ((phase < 0) | (phase >= len(PHASES)))
    if bad.any():
        raise ConfigError(f"{path}: phase code {int(phase[bad][0])} at frame {int(np.flatnonzero(bad)[0])} is not "
                          f"{NO_EXPOSURE} (no exposure) or an index of {PHASES}")
    if isinstance(metrics, str) or not isinstance(metrics, Sequence) or not metrics:
        raise ConfigError(f"{path}: metrics={metrics!r} must be a non-empty sequence of names from {tuple(METRICS)}")
    for m in metrics:
        if m not in METRICS:
            raise ConfigError(f"{path}: metric '{m}' is unknown; choose from {', '.join(METRICS)}")
    if not isinstance(errors, Mapping):
        raise ConfigError(f"{path}: errors must be a dict estimator name -> FrameErrors, "
                          f"not {type(errors).__name__}")
    for name, fe in errors.items():
        if not isinstance(fe, FrameErrors):
            raise ConfigError(f"{path}: errors['{name}'] is a {type(fe).__name__}, not scenarios.metrics.FrameErrors")
        for m in metrics:
            if m not in fe.values:
                raise ConfigError(f"{path}: errors['{name}'] has no metric '{m}'")
            if np.shape(fe.values[m]) != time_s.shape:
                raise ConfigError(f"{path}: errors['{name}'].values['{m}'] has shape {np.shape(fe.values[m])}, "
                                  f"the clock has {time_s.shape}")
    return time_s, phase.astype(np.int64)


def plot_errors(time_s: np.ndarray, phase: np.ndarray, errors: Mapping[str, FrameErrors], path: str | os.PathLike,
                title: str = "", metrics: Sequence[str] = ("mpjpe_mm", "te_cm")) -> Path:
    """Plot per-frame errors over time and write them as a PNG at `path` (atomically).

    time_s: (T,) IMU clock; phase: (T,) IMU-clock phase codes (`scenarios.metrics.imu_phases`,
    NO_EXPOSURE frames unshaded); errors: estimator name -> FrameErrors on that clock (may be empty:
    the phases alone are drawn). One panel per metric (axis label with its unit from METRICS), one
    line per estimator (NaN frames stay gaps), phases shaded, re-entries as vertical lines. The
    image is PLOT_WIDTH_IN x (PANEL_HEIGHT_IN per panel + LEGEND_HEIGHT_IN) inches at PLOT_DPI."""
    path = check_output_path(path, ".png", "error plot")
    time_s, phase = _check_inputs(time_s, phase, errors, metrics, path)
    n = len(metrics)
    fig = Figure(figsize=(PLOT_WIDTH_IN, PANEL_HEIGHT_IN * n + LEGEND_HEIGHT_IN), dpi=PLOT_DPI, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(n, 1, sharex=True, squeeze=False)[:, 0]
    rects, codes = _phase_spans(time_s, phase)
    span_colours = [PHASE_COLOURS[PHASES[c]] for c in codes]
    t_reentry = time_s[reentries(phase)]
    line_colours = {name: f"C{k % 10}" for k, name in enumerate(errors)}
    for ax, metric in zip(axes, metrics):
        if len(rects):
            ax.add_collection(PolyCollection(rects, facecolors=span_colours, edgecolors="none", alpha=PHASE_ALPHA,
                                             transform=ax.get_xaxis_transform(), zorder=0), autolim=False)
        for t in t_reentry:  # a few per recording
            ax.axvline(t, color=REENTRY_COLOUR, linestyle="--", linewidth=1.2, zorder=1)
        for name, fe in errors.items():
            ax.plot(time_s, np.asarray(fe.values[metric], float), color=line_colours[name], linewidth=1.3, zorder=2)
        ax.set_ylabel(f"{metric} ({METRICS[metric]})")
        ax.set_ylim(bottom=0.0)  # every metric is a non-negative error; an all-NaN panel keeps the default top
        ax.grid(True, alpha=0.3, linewidth=0.5)
    axes[0].set_xlim(time_s[0], time_s[-1])
    axes[-1].set_xlabel("time (s, IMU clock)")
    if title:
        fig.suptitle(title)
    handles = [Line2D([], [], color=line_colours[name], linewidth=1.5, label=name) for name in errors]
    handles += [Patch(facecolor=PHASE_COLOURS[PHASES[c]], alpha=PHASE_ALPHA, label=PHASES[c].replace("_", " "))
                for c in np.unique(codes)]
    if len(t_reentry):
        handles.append(Line2D([], [], color=REENTRY_COLOUR, linestyle="--", label="re-entry"))
    if handles:
        fig.legend(handles=handles, loc="outside lower center", ncol=min(len(handles), 6), frameon=False)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=PLOT_DPI)
    return path
