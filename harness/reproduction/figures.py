"""matplotlib figures: a run figure in the paper's layout (Figs. 3-6: position vs reference, control voltage and
differential pressure against time, SMC and FSMC side by side) extended by the tracking error, the switching
function s(t) and two phase portraits; and the envelope of a robustness sweep.

Phase portraits of the third-order axis. The errors are e1 = x - x_ref, e2 = v - v_ref, e3 = a - a_ref and the
switching function is s = e3 + c2 e2 + c1 e1 (32), so the sliding surface s = 0 is a plane in (e1, e2, e3).
  - "e against de/dt": (e1, e2) with the line c1 e1 + c2 e2 = 0, which is the section of s = 0 at e3 = 0 (the
    points of the plane where the acceleration error vanishes), not the surface itself: off that line a state
    can still have s = 0 with e3 = -(c1 e1 + c2 e2). On the surface the error obeys e1'' + c2 e1' + c1 e1 = 0.
  - "sliding line": e3 against c1 e1 + c2 e2, computed from the recorded signals as s - e3 (no assumed c1, c2).
    This projection maps the plane s = 0 exactly onto the line e3 = -(c1 e1 + c2 e2), and the vertical distance
    of a point from the line is exactly s: reaching is the approach to the line, sliding is motion along it, and
    chattering is the spread across it.
Lines are broken at the reference's steps, where e1 jumps.
"""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from harness.analysis.metrics import segments  # noqa: E402
from harness.analysis.sweep import SweepResult  # noqa: E402
from harness.output.results import save_figure  # noqa: E402


def _save(fig: plt.Figure, path: Path) -> None:
    """Save a PNG atomically at 110 dpi (harness.output.results.save_figure)."""
    save_figure(fig, path, dpi=110)


def _finish(fig: plt.Figure, axes, ylabels: tuple[str, ...], title: str, path: Path) -> None:
    """Grid, time axis, row labels, legend and title shared by every figure; then save it."""
    for ax in axes.flat:
        ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    for ax, label in zip(axes[:, 0], ylabels):
        ax.set_ylabel(label)
    axes[0, 0].legend(loc="best", fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    _save(fig, path)


#: Records longer than this are drawn as the min-max band of MAX_POINTS bins (a line per sample would only be
#: slower to draw and no more visible at the figure's resolution).
MAX_POINTS = 4000


def _trace(ax: plt.Axes, t: pd.Series, y: pd.Series, style: str, **kwargs: object) -> None:
    """Plot y(t) as a line, or as the per-bin min-max band when the record has more than MAX_POINTS samples."""
    if len(t) <= MAX_POINTS:
        ax.plot(t, y, style, **kwargs)
        return
    n = len(t) // MAX_POINTS
    m = n * (len(t) // n)
    bins = y.to_numpy()[:m].reshape(-1, n)
    t_bins = t.to_numpy()[:m].reshape(-1, n)[:, 0]
    ax.fill_between(t_bins, bins.min(axis=1), bins.max(axis=1), color=style.lstrip("k-") or "k", lw=0.5,
                    label=kwargs.get("label"))


#: Share of the run shown in the zoom panel of the tracking error: the end of the last reference segment.
ZOOM_SHARE = 0.02

PORTRAIT_NOTE = ("Phase portraits (dot: start; lines broken at reference steps). \"e against de/dt\": e1 = x - x_ref "
                 "against e2 = v - v_ref, dashed: c1 e1 + c2 e2 = 0, the section of the sliding surface s = 0 at "
                 "e3 = 0 only. \"Sliding line\": e3 = a - a_ref against c1 e1 + c2 e2 (= s - e3, from the recorded "
                 "s); there the dashed line e3 = -(c1 e1 + c2 e2)\nis exactly the surface s = 0 of (32) and the "
                 "vertical distance to it is s: reaching is the approach to the line, sliding the motion along it, "
                 "chattering the spread across it.")


def _broken(frame: pd.DataFrame, values: np.ndarray) -> np.ndarray:
    """values as floats with NaN at every sample where x_ref changes, so that a line is not drawn across a step."""
    out = np.asarray(values, dtype=float).copy()
    out[np.flatnonzero(np.diff(frame["x_ref"].to_numpy()) != 0) + 1] = np.nan
    return out


def zoom_window(x_ref: np.ndarray) -> slice:
    """The last ZOOM_SHARE of the run (at least 10 samples), ending at the last sample of the last reference
    segment of at least MIN_SEGMENT_SAMPLES (a step on the very last samples is left out)."""
    last = segments(x_ref)[-1] if segments(x_ref) else slice(0, len(x_ref))
    n = max(10, int(round(ZOOM_SHARE * len(x_ref))))
    return slice(max(last.start, last.stop - n), last.stop)


def _error_zoom(ax: plt.Axes, t: np.ndarray, e_mm: np.ndarray, window: slice) -> None:
    """Zoom panel: e minus its mean over `window` in um, with the peak-to-peak value and the median step-to-step
    change written in it."""
    tw, ew = t[window], 1000.0 * (e_mm[window] - np.mean(e_mm[window]))
    ax.plot(tw, ew, "C3.-" if len(tw) <= 200 else "C3-", lw=0.7, ms=3)
    ax.set_title(f"zoom on e over t = {tw[0]:.3f} - {tw[-1]:.3f} s (mean {np.mean(e_mm[window]):.4g} mm):\n"
                 f"peak-to-peak {np.ptp(ew):.3g} um, median |change per sample| "
                 f"{np.median(np.abs(np.diff(ew))):.3g} um", fontsize=7.5, pad=3)
    ax.tick_params(labelsize=8)


def _include_origin(ax: plt.Axes) -> None:
    """Widen the axis limits to include (0, 0), the target of both portraits, with a 5% margin."""
    x0, x1 = ax.get_xlim()
    y0, y1 = ax.get_ylim()
    x0, x1, y0, y1 = min(x0, 0.0), max(x1, 0.0), min(y0, 0.0), max(y1, 0.0)
    ax.set_xlim(x0 - 0.05 * (x1 - x0), x1 + 0.05 * (x1 - x0))
    ax.set_ylim(y0 - 0.05 * (y1 - y0), y1 + 0.05 * (y1 - y0))


def _portraits(ax_e: plt.Axes, ax_s: plt.Axes, frame: pd.DataFrame, c: tuple[float, float]) -> None:
    """The two phase portraits of the module docstring: (e1, e2) with c1 e1 + c2 e2 = 0, and e3 against
    c1 e1 + c2 e2 with the sliding line."""
    e1 = _broken(frame, frame["x"] - frame["x_ref"])
    e2 = _broken(frame, frame["v"] - frame["v_ref"])
    e3 = _broken(frame, frame["a"] - frame["a_ref"])
    w = _broken(frame, frame["s"] - (frame["a"] - frame["a_ref"]))
    for ax, h, v, color in ((ax_e, 1e3 * e1, 1e3 * e2, "C0"), (ax_s, w, e3, "C4")):
        ax.plot(h, v, color, lw=0.6)
        ax.plot(h[:1], v[:1], "ko", ms=4)
        _include_origin(ax)
        ax.grid(alpha=0.3)
        ax.tick_params(labelsize=7)
    lim = np.array(ax_e.get_xlim())
    ax_e.plot(lim, -c[0] / c[1] * lim, "k--", lw=0.9)
    ax_e.set_xlim(*lim)
    ax_e.set_xlabel("e = x - x_ref [mm]", fontsize=8)
    ax_e.set_ylabel("de/dt [mm/s]", fontsize=8)
    lim = np.array(ax_s.get_xlim())
    ax_s.plot(lim, -lim, "k--", lw=0.9)
    ax_s.set_xlim(*lim)
    ax_s.set_xlabel("c1 e1 + c2 e2 = s - e3 [m/s2]", fontsize=8)
    ax_s.set_ylabel("e3 = a - a_ref [m/s2]", fontsize=8)


def paper_layout(frames: dict[str, pd.DataFrame], title: str, path: Path, zoom: bool = False,
                 c: tuple[float, float] = (100.0, 20.0)) -> None:
    """One column per controller (e.g. SMC, FSMC), rows: x and x_ref [m]; tracking error e = x - x_ref [mm];
    with `zoom`, e over zoom_window() in um; u [V]; p_L [MPa]; s [m/s2]; and the two phase portraits of the
    module docstring side by side (c = (c1, c2) of (32), for the line c1 e + c2 de/dt = 0)."""
    ncols = len(frames)
    rows = ["position [m]", "error e = x - x_ref [mm]", "control voltage u [V]", "differential pressure [MPa]",
            "switching function s [m/s2]"]
    if zoom:
        rows.insert(2, "zoom: e - mean [um]")
    fig = plt.figure(figsize=(6.0 * ncols, 2.2 * len(rows) + 4.4))
    grid = fig.add_gridspec(len(rows) + 1, 2 * ncols, height_ratios=[1.0] * len(rows) + [1.9], hspace=0.4,
                            wspace=0.55)
    axes = np.empty((len(rows), ncols), dtype=object)
    for col, (label, frame) in enumerate(frames.items()):
        series = [row for row in range(len(rows)) if not rows[row].startswith("zoom")]
        for row in range(len(rows)):
            share = axes[0, col] if row and row in series else None
            axes[row, col] = fig.add_subplot(grid[row, 2 * col:2 * col + 2], sharex=share)
        t = frame["time"]
        error_mm = 1e3 * (frame["x"] - frame["x_ref"])
        signals = [(frame["x"], "C0"), (error_mm, "C3"), (frame["u"], "C1"), (frame["p_L"] / 1e6, "C2"),
                   (frame["s"], "C4")]
        _trace(axes[0, col], t, frame["x_ref"], "k--", lw=1, label="reference")
        for row, (values, color) in zip(series, signals):
            _trace(axes[row, col], t, values, color, lw=1.2 if row == 0 else 0.8,
                   **({"label": "piston position"} if row == 0 else {}))
        axes[series[-1], col].axhline(0.0, color="k", lw=0.6)
        axes[0, col].set_title(label)
        if zoom:
            _error_zoom(axes[2, col], t.to_numpy(), error_mm.to_numpy(), zoom_window(frame["x_ref"].to_numpy()))
        for row in series[:-1]:
            axes[row, col].tick_params(labelbottom=False)
        axes[series[-1], col].set_xlabel("time [s]")
        ax_e = fig.add_subplot(grid[len(rows), 2 * col])
        ax_s = fig.add_subplot(grid[len(rows), 2 * col + 1])
        ax_e.set_title(f"{label}: e against de/dt", fontsize=9)
        ax_s.set_title(f"{label}: sliding line", fontsize=9)
        _portraits(ax_e, ax_s, frame, c)
    for ax in axes.flat:
        ax.grid(alpha=0.3)
    for ax, label in zip(axes[:, 0], rows):
        ax.set_ylabel(label, fontsize=8)
    axes[0, 0].legend(loc="best", fontsize=8)
    fig.suptitle(title)
    fig.text(0.01, 0.005, PORTRAIT_NOTE, fontsize=7, va="bottom", wrap=True)
    fig.subplots_adjust(left=0.08, right=0.98, top=0.955, bottom=0.075)
    _save(fig, path)


def sweep_envelope(results: list[SweepResult], title: str, path: Path) -> None:
    """Envelope of x (top: min-max and 5th-95th percentile) and u (bottom: min-max) over the sweep's runs, with
    the nominal run and the lower end stop, per controller; the title says how many plants touched an end stop."""
    fig, axes = plt.subplots(2, len(results), figsize=(5.2 * len(results), 5.5), sharex=True, squeeze=False)
    for col, res in enumerate(results):
        env = res.envelope
        axes[0, col].fill_between(env["time"], env["x_min"], env["x_max"], color="C0", alpha=0.15,
                                  label=f"{len(res.runs)} runs, min-max")
        axes[0, col].fill_between(env["time"], env["x_p05"], env["x_p95"], color="C0", alpha=0.35,
                                  label="5th-95th percentile")
        axes[0, col].plot(env["time"], env["x_nominal"], "C0", lw=1, label="nominal plant")
        axes[0, col].plot(env["time"], env["x_ref"], "k--", lw=1, label="reference")
        axes[0, col].axhline(0.0, color="k", lw=1.2, ls=":", label="lower end stop (x = 0)")
        heading = res.controller.upper()
        if "lower_stop_time" in res.runs:
            touched = int(((res.runs["lower_stop_time"] > 0) | (res.runs["upper_stop_time"] > 0)).sum())
            heading += f": {touched} of {len(res.runs)} plants touch an end stop"
        axes[0, col].set_title(heading, fontsize=10)
        axes[1, col].fill_between(env["time"], env["u_min"], env["u_max"], color="C1", alpha=0.4)
    _finish(fig, axes, ("position [m]", "control voltage [V]"), title, path)
