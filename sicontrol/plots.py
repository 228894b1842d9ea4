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


def plot_reward_terms(config) -> plt.Figure:
    """Each registered term of a composite over its main input, with the file's parameters."""
    from sicontrol.rewards.registry import probe_transition
    from sicontrol.signal import AMBER

    terms = {spec.name: (spec, weight, params) for spec, weight, params in config.terms}
    panels = []
    if "efficiency" in terms:
        def eff(spec, p):
            gap = np.linspace(0.2, 80, 400)
            return [(f"v = {v:g} m/s", gap, spec.values(probe_transition(gap=gap, eff_gap=gap, fv_v=v), p))
                    for v in (0, 5, 10, 15)], "gap S (m)"
        panels.append(("efficiency", eff))
    if "acceleration" in terms:
        def acc(spec, p):
            a = np.linspace(p.a_min, p.a_max, 400)
            return [("", a, spec.values(probe_transition(fv_a=a, a_cmd=a), p))], "acceleration (m/s²)"
        panels.append(("acceleration", acc))
    if "jerk" in terms:
        def jerk(spec, p):
            j = np.linspace(-(p.a_max - p.a_min) / 0.04, (p.a_max - p.a_min) / 0.04, 801)
            a = np.clip(j * 0.04, p.a_min, p.a_max)
            tr = probe_transition(fv_a=a, jerk=a / 0.04, a_cmd=a, a_cmd_prev=0.0)
            return [("", a / 0.04, spec.values(tr, p))], "jerk (m/s³)"
        panels.append(("jerk", jerk))
    if "ttc" in terms:
        def ttc(spec, p):
            t = np.linspace(0.01, 2 * p.threshold, 400)
            tr = probe_transition(gap=10 * t, eff_gap=10 * t, fv_v=15.0, lv_v=5.0, eff_v=5.0)
            return [("", t, spec.values(tr, p))], "TTC (s)"
        panels.append(("ttc", ttc))
    if "speed" in terms:
        def spd(spec, p):
            v = np.linspace(0, 2 * p.v_limit, 400)
            return [("", v, spec.values(probe_transition(fv_v=v), p))], "speed (m/s)"
        panels.append(("speed", spd))
    if "signal" in terms:
        def sig(spec, p):
            d = np.linspace(0.5, 120, 400)
            out = []
            for v in (8.0, 12.0, 15.0):
                tr = probe_transition(fv_x=-d, d_tl=d, fv_v=v, fv_a=-1.0, a_cmd=-1.0,
                                      phase=AMBER, lv_beyond=True)
                out.append((f"amber, braking, v = {v:g}", d, spec.values(tr, p)))
            return out, "distance to stop line d_tl (m)"
        panels.append(("signal", sig))
    cols = 3
    rows = max(1, int(np.ceil(len(panels) / cols)))
    fig, axes = plt.subplots(rows, cols, figsize=(13, 3.6 * rows), squeeze=False)
    for ax, (name, fn) in zip(axes.flat, panels):
        spec, weight, p = terms[name]
        curves, xlabel = fn(spec, p)
        for label, x, y in curves:
            ax.plot(x, y, label=label or None)
        ax.set_title(f"{name} (weight {weight:g})")
        ax.set_xlabel(xlabel)
        ax.set_ylabel("f (unweighted)")
        ax.grid(alpha=0.3)
        if any(label for label, _, _ in curves):
            ax.legend(fontsize=8)
    for ax in list(axes.flat)[len(panels):]:
        ax.axis("off")
    fig.tight_layout()
    return fig


def plot_training_curves(progress: dict[str, pd.DataFrame], window: int = 50) -> plt.Figure:
    """Rolling episode return over episodes, one line per run (like the paper's training figure),
    with the raw returns faint behind."""
    fig, axes = plt.subplots(1, 2, figsize=(12, 4))
    for i, (name, df) in enumerate(progress.items()):
        if df.empty:
            continue
        colour = f"C{i}"
        rolling = df["return"].rolling(window, min_periods=1).mean()
        axes[0].plot(df["episode"], df["return"], color=colour, alpha=0.15, lw=0.8)
        axes[0].plot(df["episode"], rolling, color=colour, lw=1.6, label=name)
        lo, hi = rolling.min(), rolling.max()
        axes[1].plot(df["episode"], (rolling - lo) / (hi - lo) if hi > lo else rolling * 0,
                     color=colour, label=name)
    axes[0].set_title(f"episode return (rolling mean of {window})")
    axes[1].set_title("normalised rolling return (min-max), as in the paper")
    for ax in axes:
        ax.set_xlabel("episode")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    return fig


OUTCOME_COLOURS = {"crossed in green": "#2ca02c", "crossed in amber": "#ffbf00",
                   "stopped at red": "#1f77b4", "red violation": "#d62728", "collision": "#000000",
                   "did not cross": "#bbbbbb", "no collision": "#2ca02c"}


def plot_outcome_matrix(summary: pd.DataFrame, grid_keys: list[str]) -> plt.Figure:
    """One panel per controller: the cases laid out by the first two list-valued grid keys (rows:
    the first, e.g. entry time in the cycle; columns: the second, e.g. initial speed), each cell
    coloured by its outcome."""
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    axes_keys = [k for k in grid_keys if k in summary and summary[k].nunique() > 1
                 and summary.groupby("controller")[k].nunique().max() < len(summary)][:2]
    controllers = list(dict.fromkeys(summary["controller"]))
    labels = list(OUTCOME_COLOURS)
    cmap = ListedColormap([OUTCOME_COLOURS[k] for k in labels])
    fig, axes = plt.subplots(1, len(controllers), figsize=(4.2 * len(controllers) + 1.5, 5.2),
                             squeeze=False)
    for ax, name in zip(axes[0], controllers):
        df = summary[summary["controller"] == name]
        rows = sorted(df[axes_keys[0]].unique()) if axes_keys else [0]
        cols = sorted(df[axes_keys[1]].unique()) if len(axes_keys) > 1 else [0]
        grid = np.full((len(rows), len(cols)), np.nan)
        for _, r in df.iterrows():
            i = rows.index(r[axes_keys[0]]) if axes_keys else 0
            j = cols.index(r[axes_keys[1]]) if len(axes_keys) > 1 else 0
            grid[i, j] = labels.index(r["outcome"])
        ax.imshow(grid, cmap=cmap, vmin=-0.5, vmax=len(labels) - 0.5, aspect="auto", origin="upper")
        ax.set_yticks(range(len(rows)), [f"{v:g}" for v in rows])
        ax.set_xticks(range(len(cols)), [f"{v:g}" for v in cols])
        ax.set_ylabel(axes_keys[0] if axes_keys else "")
        ax.set_xlabel(axes_keys[1] if len(axes_keys) > 1 else "")
        ax.set_title(name, fontsize=10)
        ax.set_xticks(np.arange(-0.5, len(cols)), minor=True)
        ax.set_yticks(np.arange(-0.5, len(rows)), minor=True)
        ax.grid(which="minor", color="white", lw=1)
        ax.tick_params(which="minor", length=0)
    present = [k for k in labels if k in set(summary["outcome"])]
    fig.legend(handles=[Patch(color=OUTCOME_COLOURS[k], label=k) for k in present],
               loc="lower center", ncols=len(present), fontsize=9, frameon=False)
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    return fig
