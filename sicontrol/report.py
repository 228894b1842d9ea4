"""`sictl report`: the paper's measures per controller, ECDFs, trajectories, a time-space diagram and
training curves, from results data (trajectories), written as report.md with PNGs."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from sicontrol.energy import ENERGY_COLUMNS, add_energy_columns  # noqa: E402
from sicontrol.metrics import comfort_resampled, crossing_times, summarize  # noqa: E402
from sicontrol.plots import PHASE_COLOURS, plot_case, plot_training_curves  # noqa: E402
from sicontrol.inputs import InputError  # noqa: E402
from sicontrol.runs import save_figure, write_csv, write_text  # noqa: E402

TTC_THRESHOLD = 4.0  # s
COMFORT_JERK = 1.5  # m/s^3 (Treiber et al.)
S0, T_HEADWAY = 2.0, 1.5  # desired gap S* = s0 + v T


@dataclass
class Source:
    """One controller's trajectories on the report's scenario."""

    name: str
    trajectories: pd.DataFrame
    progress: pd.DataFrame | None = None  # training progress, for runs
    cases: list | None = None  # the cases the trajectories ran (for the per-case research measures)


def measures(traj: pd.DataFrame) -> dict[str, float]:
    """The paper's measures, each over every step of every case (rows with t > 0).

    - min TTC (s); share of time with TTC < 4 s, over the steps where the FV is closing in;
    - median of gap - S*, S* = 2 + 1.5 v (m);
    - mean |jerk| (m/s^3); share of steps with |jerk| < 1.5 m/s^3;
    - max decel (m/s^2, positive); travel time: mean time from the start of a case to the FV's
      crossing of the stop line, over the cases with a signal that cross (s; NaN without a signal,
      where there is no stop line: d_tl is NaN);
    - RMS jerk and 95th percentile of |jerk| at 10 Hz (m/s^3): the per-case figures of
      `metrics.comfort_resampled`, averaged over the cases.
    """
    moving = traj[traj["t"] > 0]
    closing = moving[np.isfinite(moving["ttc"])]
    case_of = traj.groupby("case")
    signalised = traj["d_tl"].notna().groupby(traj["case"]).any()
    cross = crossing_times(traj)[signalised]
    comfort = comfort_resampled(traj)
    return {
        "cases": int(traj["case"].nunique()),
        "collisions": int(case_of["collision"].any().sum()),
        "red violations": int(case_of["red_violation"].any().sum()),
        "min TTC (s)": float(moving["ttc"].min()),
        "time TTC < 4 s (%)": 100 * float((closing["ttc"] < TTC_THRESHOLD).mean()) if len(closing) else 0.0,
        "median gap - S* (m)": float((moving["gap"] - (S0 + T_HEADWAY * moving["fv_v"])).median()),
        "mean |jerk| (m/s³)": float(moving["jerk"].abs().mean()),
        "time |jerk| < 1.5 (%)": 100 * float((moving["jerk"].abs() < COMFORT_JERK).mean()),
        "max decel (m/s²)": float(max(0.0, -moving["fv_a"].min())),
        "travel time to line (s)": float(cross.mean()) if cross.notna().any() else float("nan"),
        "RMS jerk 10 Hz (m/s³)": float(comfort["rms_jerk_10hz"].mean()),
        "p95 |jerk| 10 Hz (m/s³)": float(comfort["p95_abs_jerk_10hz"].mean()),
    }


def ecdf(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    x = np.sort(values[np.isfinite(values)])
    return x, np.arange(1, len(x) + 1) / max(len(x), 1)


def ecdf_figure(sources: list[Source]) -> plt.Figure:
    """ECDFs of TTC (0-50 s), gap and |jerk| like the paper's figure, S* on the gap panel."""
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    for i, src in enumerate(sources):
        m = src.trajectories[src.trajectories["t"] > 0]
        ttc = m["ttc"].to_numpy()
        for ax, values in zip(axes, (ttc[(ttc >= 0) & (ttc <= 50)], m["gap"].to_numpy(),
                                     m["jerk"].abs().to_numpy())):
            ax.plot(*ecdf(values), color=f"C{i}", label=src.name,
                    ls="--" if src.name == "human" else "-")
        if i == 0:
            axes[1].plot(*ecdf((S0 + T_HEADWAY * m["fv_v"]).to_numpy()), color="grey", ls=":",
                         label=f"S* = s0 + vT ({src.name})")
    for ax, label in zip(axes, ("TTC (s), 0-50 s", "gap (m)", "|jerk| (m/s³)")):
        ax.set_xlabel(label)
        ax.set_ylabel("ECDF")
        ax.grid(alpha=0.3)
    axes[1].set_xlim(0, 120)
    axes[2].set_xscale("symlog", linthresh=0.1)
    axes[0].legend(fontsize=8)
    axes[1].legend(fontsize=8)
    fig.tight_layout()
    return fig


def time_space_figure(sources: list[Source], case: int) -> plt.Figure:
    """Position over time of the LV and each FV for one case, the stop line drawn with its
    green/amber/red bands: the picture traffic engineers read first."""
    fig, ax = plt.subplots(figsize=(10, 5))
    base = sources[0].trajectories
    df = base[base["case"] == case]
    ax.plot(df["t"], df["lv_x"], color="black", lw=1.4, label="LV")
    for i, src in enumerate(sources):
        d = src.trajectories[src.trajectories["case"] == case]
        ax.plot(d["t"], d["fv_x"], color=f"C{i}", lw=1.4, label=f"FV: {src.name}",
                ls="--" if src.name == "human" else "-")
    if "tl" in df and (df["tl"].astype(str) != "none").any():
        t, tl = df["t"].to_numpy(), df["tl"].astype(str).to_numpy()
        start = 0
        for k in range(1, len(t) + 1):
            if k == len(t) or tl[k] != tl[start]:
                ax.plot([t[start], t[min(k, len(t) - 1)]], [0, 0], color=PHASE_COLOURS.get(tl[start], "grey"),
                        lw=6, solid_capstyle="butt")
                start = k
    lo = min(df["fv_x"].min(), df["lv_x"].min())
    ax.set_ylim(lo - 5, max(df["fv_x"].max(), 0) + 30)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("position x (m, stop line at 0)")
    ax.set_title(f"time-space diagram, case {case}")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def _table_md(df: pd.DataFrame) -> str:
    cols = list(df.columns)
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for _, r in df.iterrows():
        # a measure that is undefined here (a travel time without a signal) reads as a dash
        cells = [("–" if np.isnan(v) else f"{v:.3g}") if isinstance(v, (float, np.floating))
                 else str(v) for v in r]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def check_cases(requested: list[int], available: list[int]) -> None:
    """Every `--case` asked for is one of the report's cases; else an InputError listing them."""
    unknown = sorted(set(requested) - set(int(c) for c in available))
    if unknown:
        have = f"{len(available)} case(s), {min(available)} to {max(available)}" \
            if len(available) else "no cases"
        raise InputError(f"no case {', '.join(map(str, unknown))} in the report (it has {have}: "
                         "the first source's)", field="--case")


def build_report(sources: list[Source], out_dir: Path, scenario_name: str,
                 cases: list[int] | None = None) -> Path:
    """Write report.md and its figures into out_dir; `cases` (default: three spread over the
    first source's) must be among the first source's cases."""
    all_cases = sorted(sources[0].trajectories["case"].unique())
    if cases:
        check_cases(cases, all_cases)
    table = pd.DataFrame([{"controller": s.name, **measures(s.trajectories)} for s in sources])
    fig = ecdf_figure(sources)
    save_figure(out_dir / "ecdf.png", fig)
    plt.close(fig)
    research_md, research_table = research_section(sources, out_dir)
    all_cases = sorted(sources[0].trajectories["case"].unique())
    chosen = cases or list(all_cases[:: max(1, len(all_cases) // 3)][:3])
    panels = []
    for c in chosen:
        base = sources[0].trajectories
        others = {s.name: s.trajectories[s.trajectories["case"] == c] for s in sources[1:]}
        first = base[base["case"] == c]
        fig = plot_case(first.assign(), title=f"{scenario_name} case {c}: {sources[0].name}",
                        agents=others)
        save_figure(out_dir / f"case_{c:03d}.png", fig)
        plt.close(fig)
        fig = time_space_figure(sources, c)
        save_figure(out_dir / f"time_space_{c:03d}.png", fig)
        plt.close(fig)
        panels.append(c)
    runs = {s.name: s.progress for s in sources if s.progress is not None and not s.progress.empty}
    if runs:
        fig = plot_training_curves(runs)
        save_figure(out_dir / "training_curves.png", fig)
        plt.close(fig)
    md = [f"# Report: {scenario_name}", "",
          "Measures over every step of every case (`sicontrol.report.measures`): TTC against the real "
          "leader, its share below 4 s counted over the steps where the follower is closing in; "
          "S* = 2 + 1.5 v; jerk = (a_t - a_{t-1})/dt of the applied acceleration, its share below "
          "1.5 m/s^3 counted over all steps; travel time from the start of a case to the stop line.",
          "", _table_md(table), "", "## ECDFs", "", "![ECDFs of TTC, gap and jerk](ecdf.png)", ""]
    for c in panels:
        md += [f"## Case {c}", "", f"![trajectories](case_{c:03d}.png)", "",
               f"![time-space diagram](time_space_{c:03d}.png)", ""]
    if runs:
        md += ["## Training", "", "![training curves](training_curves.png)", ""]
    md += research_md
    write_text(out_dir / "report.md", "\n".join(md))
    write_csv(out_dir / "measures.csv", table)
    if research_table is not None:
        write_csv(out_dir / "research_measures.csv", research_table)
    return out_dir / "report.md"


# -- Energy, mobility and surrogate safety (issue 13) ----------------------------------------------
def pooled_measures(summary: pd.DataFrame) -> dict[str, float]:
    """Energy, mobility and surrogate-safety measures pooled over the cases of a summary
    (`metrics.summarize`): consumption per distance as total energy over total distance; the share
    of the cases with a signal that cross the stop line (NaN where no case has a signal); travel
    time to the line and delay as means over the cases that cross; stops, time stopped, TET and
    TIT as means per case; DRAC as the maximum; headway and gap as the minimum; the shield's share
    of all steps."""
    crossing = summary[summary["crossed_at"].notna()]
    signalled = int(summary["has_signal"].sum())
    nan = float("nan")
    distance = float(summary["distance_m"].sum())
    per_100km = 1e5 / distance if distance > 0 else nan
    return {
        "fuel (L/100 km)": float(summary["fuel_ml"].sum()) / 1000.0 * per_100km,
        "EV (kWh/100 km)": float(summary["ev_kwh"].sum()) * per_100km,
        "crossed (%)": 100.0 * len(crossing) / signalled if signalled else nan,
        "travel time to line (s)": float(crossing["crossed_at"].mean()) if len(crossing) else nan,
        "delay (s)": float(crossing["delay_s"].mean()) if len(crossing) else nan,
        "stops per case": float(summary["stops"].mean()),
        "time stopped per case (s)": float(summary["stopped_s"].mean()),
        "red violations": int(summary["red_violation"].sum()),
        "collisions": int(summary["collision"].sum()),
        "min gap (m)": float(summary["min_gap"].min()),
        "TET per case (s)": float(summary["tet_s"].mean()),
        "TIT per case (s²)": float(summary["tit_s2"].mean()),
        "max DRAC (m/s²)": float(summary["drac_max"].max()),
        "min time headway (s)": float(summary["min_time_headway_s"].min()),
        "shield (%)": 100.0 * float(summary["shield_steps"].sum()) / max(int(summary["steps"].sum()), 1),
    }


RESEARCH_ECDFS = [("fuel_l_per_100km", "fuel (L/100 km) per case"),
                  ("ev_kwh_per_100km", "EV energy (kWh/100 km) per case"),
                  ("delay_s", "delay to the stop line (s) per case"),
                  ("stopped_s", "time stopped (s) per case"),
                  ("tet_s", "TET (s) per case"), ("drac_max", "max DRAC (m/s²) per case")]


def research_ecdf_figure(summaries: dict[str, pd.DataFrame]) -> plt.Figure:
    """ECDFs over cases of the per-case energy, mobility and surrogate-safety measures."""
    fig, axes = plt.subplots(2, 3, figsize=(15, 8))
    for i, (name, sm) in enumerate(summaries.items()):
        for ax, (col, _) in zip(axes.flat, RESEARCH_ECDFS):
            ax.step(*ecdf(sm[col].to_numpy(dtype=float)), where="post", color=f"C{i}", label=name,
                    ls="--" if name == "human" else "-")
    for ax, (_, label) in zip(axes.flat, RESEARCH_ECDFS):
        ax.set_xlabel(label)
        ax.set_ylabel("ECDF over cases")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    fig.tight_layout()
    return fig


def tradeoff_figure(points: list[tuple[str, str, dict[str, float]]], title: str = "") -> plt.Figure:
    """Fuel per 100 km against travel time to the stop line: one point per (label, group,
    pooled measures), coloured by group (a controller, or an agent over its seeds); a point whose
    travel time averages only some of the cases says what share crosses."""
    fig, ax = plt.subplots(figsize=(7.5, 5.5))
    groups = list(dict.fromkeys(g for _, g, _ in points))
    for label, group, m in points:
        x, y = m["travel time to line (s)"], m["fuel (L/100 km)"]
        if not (np.isfinite(x) and np.isfinite(y)):
            continue
        ax.scatter(x, y, color=f"C{groups.index(group)}", s=40, zorder=3,
                   label=group if label == next(lb for lb, g, _ in points if g == group) else None)
        crossed = m.get("crossed (%)", 100.0)
        note = f" ({crossed:.0f} % of cases cross)" if 0 < crossed < 100 else ""
        ax.annotate(label + note, (x, y), textcoords="offset points", xytext=(4, 4), fontsize=7)
    ax.set_xlabel("mean travel time to the stop line (s)")
    ax.set_ylabel("fuel (L/100 km, VT-CPFM-1 car)")
    ax.set_title(title or "fuel against travel time")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def research_section(sources: list[Source], out_dir: Path) -> tuple[list[str], pd.DataFrame | None]:
    """The report's energy, mobility and surrogate-safety table, ECDFs and trade-off figure, for
    the sources whose cases are known (markdown lines, the table)."""
    summaries: dict[str, pd.DataFrame] = {}
    for src in sources:
        if src.cases is None:
            continue
        traj = src.trajectories
        if not set(ENERGY_COLUMNS) <= set(traj.columns):
            traj = add_energy_columns(traj, src.cases)
        summaries[src.name] = summarize(traj, src.cases)
    if not summaries:
        return ["## Energy, mobility and surrogate safety", "",
                "Not available: no source's cases are known (a directory without its scenario file).",
                ""], None
    table = pd.DataFrame([{"controller": n, **pooled_measures(sm)} for n, sm in summaries.items()])
    fig = research_ecdf_figure(summaries)
    save_figure(out_dir / "ecdf_research.png", fig)
    plt.close(fig)
    fig = tradeoff_figure([(n, n, pooled_measures(sm)) for n, sm in summaries.items()])
    save_figure(out_dir / "tradeoff.png", fig)
    plt.close(fig)
    skipped = [s.name for s in sources if s.cases is None]
    md = ["## Energy, mobility and surrogate safety", "",
          "Per case from `sicontrol.metrics.summarize`, pooled by `sicontrol.report.pooled_measures`: "
          "fuel of the VT-CPFM-1 petrol car and battery energy of the VT-CPEM electric car as total "
          "energy over total distance driven; delay = time to the stop line minus the time at "
          "v_limit, over the cases that cross; a stop is a run of v < 0.1 m/s after t = 0; TET/TIT "
          "against the real leader with a 4 s threshold (Minderhoud and Bovy 2001); DRAC = (v_FV - "
          "v_LV)^2 / (2 S) while closing. Per-distance energy depends on the speed at the end of the "
          "stretch: compare controllers on a stretch long enough to regain speed after a stop "
          "(`signal_matrix_eco`).", "", _table_md(table), "",
          "![ECDFs of the per-case energy, mobility and safety measures](ecdf_research.png)", "",
          "![fuel against travel time, one point per controller and seed](tradeoff.png)", ""]
    if skipped:
        md += [f"Left out (their scenario file is not known): {', '.join(skipped)}.", ""]
    return md, table


def cases_of_run(config: dict) -> list | None:
    """The cases of an eval or sweep directory, from the scenario file its config.yaml names (as
    the file is now); None when that file is gone or no longer loads."""
    from sicontrol.inputs import InputError
    from sicontrol.scenario import load_cases

    file = config.get("scenario_file")
    if not file or not Path(file).exists():
        return None
    try:
        return load_cases(file).cases
    except InputError:
        return None
