"""matplotlib figures in the paper's layout (Figs. 3-6): position vs reference, control voltage and differential
pressure against time, SMC and FSMC side by side; and the envelope of a robustness sweep."""
from __future__ import annotations

import io
import os
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402

from .sweep import SweepResult  # noqa: E402


def _save(fig: plt.Figure, path: Path) -> None:
    """Save a PNG atomically (temporary file, then rename)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110)
    plt.close(fig)
    handle, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    with os.fdopen(handle, "wb") as stream:
        stream.write(buffer.getvalue())
    os.chmod(tmp, 0o644)
    os.replace(tmp, path)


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


def paper_layout(frames: dict[str, pd.DataFrame], title: str, path: Path) -> None:
    """Three rows (x and x_ref [m], u [V], p_L [MPa]) by one column per controller (e.g. SMC, FSMC)."""
    fig, axes = plt.subplots(3, len(frames), figsize=(5.2 * len(frames), 7.5), sharex=True, squeeze=False)
    for col, (label, frame) in enumerate(frames.items()):
        t = frame["time"]
        _trace(axes[0, col], t, frame["x_ref"], "k--", lw=1, label="reference")
        _trace(axes[0, col], t, frame["x"], "C0", lw=1.2, label="piston position")
        axes[0, col].set_title(label)
        _trace(axes[1, col], t, frame["u"], "C1", lw=0.8)
        _trace(axes[2, col], t, frame["p_L"] / 1e6, "C2", lw=0.8)
    _finish(fig, axes, ("position [m]", "control voltage [V]", "differential pressure [MPa]"), title, path)


def sweep_envelope(results: list[SweepResult], title: str, path: Path) -> None:
    """Envelope of x (top: min-max and 5th-95th percentile) and u (bottom: min-max) over the sweep's runs, with
    the nominal run, per controller."""
    fig, axes = plt.subplots(2, len(results), figsize=(5.2 * len(results), 5.5), sharex=True, squeeze=False)
    for col, res in enumerate(results):
        env = res.envelope
        axes[0, col].fill_between(env["time"], env["x_min"], env["x_max"], color="C0", alpha=0.15,
                                  label=f"{len(res.runs)} runs, min-max")
        axes[0, col].fill_between(env["time"], env["x_p05"], env["x_p95"], color="C0", alpha=0.35,
                                  label="5th-95th percentile")
        axes[0, col].plot(env["time"], env["x_nominal"], "C0", lw=1, label="nominal plant")
        axes[0, col].plot(env["time"], env["x_ref"], "k--", lw=1, label="reference")
        axes[0, col].set_title(res.controller.upper())
        axes[1, col].fill_between(env["time"], env["u_min"], env["u_max"], color="C1", alpha=0.4)
    _finish(fig, axes, ("position [m]", "control voltage [V]"), title, path)
