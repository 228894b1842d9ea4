"""Figures made from results data (DataFrames), never from live simulator objects."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

PHASE_COLOURS = {"green": "#2ca02c", "amber": "#ffbf00", "red": "#d62728"}


def shade_phases(ax: plt.Axes, t: np.ndarray, tl: np.ndarray, alpha: float = 0.12) -> None:
    """Shade the background of `ax` by signal phase over time."""
    tl = np.asarray(tl, dtype=object)
    if len(t) == 0:
        return
    start = 0
    for i in range(1, len(t) + 1):
        if i == len(t) or tl[i] != tl[start]:
            colour = PHASE_COLOURS.get(str(tl[start]))
            if colour:
                ax.axvspan(t[start], t[min(i, len(t) - 1)], color=colour, alpha=alpha, lw=0)
            start = i


def plot_case(df: pd.DataFrame, title: str = "", agents: dict[str, pd.DataFrame] | None = None
              ) -> plt.Figure:
    """Acceleration, speed, position and gap over time for the LV and FV of one case.

    `agents` optionally overlays further followers (label -> their trajectory of the same case).
    """
    followers = {"FV": df, **(agents or {})}
    fig, axes = plt.subplots(4, 1, figsize=(9, 10), sharex=True)
    t = df["t"].to_numpy()
    panels = [("lv_a", "fv_a", "acceleration (m/s²)"), ("lv_v", "fv_v", "speed (m/s)"),
              ("lv_x", "fv_x", "position (m)"), (None, "gap", "gap (m)")]
    has_signal = "tl" in df and (df["tl"].astype(str) != "none").any()
    for ax, (lv_col, fv_col, label) in zip(axes, panels):
        if has_signal:
            shade_phases(ax, t, df["tl"].astype(str).to_numpy())
        if lv_col:
            ax.plot(t, df[lv_col], color="black", lw=1.2, label="LV")
        for i, (name, f) in enumerate(followers.items()):
            ax.plot(f["t"], f[fv_col], lw=1.2, label=name, color=f"C{i}")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    if has_signal:
        axes[2].axhline(0.0, color="grey", ls="--", lw=0.8, label="stop line")
        lo = min(df["fv_x"].min(), -5.0)
        axes[2].set_ylim(lo, max(df["fv_x"].max(), 0.0) + 0.1 * abs(lo))
    axes[3].set_ylim(0, min(max(df["gap"].clip(upper=250).max(), 10), 250) * 1.05)
    axes[0].legend(loc="upper right", fontsize=8, ncols=3)
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(title)
    fig.tight_layout()
    return fig
