"""`sictl`: a thin typer layer over the library (parse, call, print). Bad input exits 2."""

from __future__ import annotations

import sys
import warnings
from pathlib import Path
from typing import Annotated, Optional

import numpy as np
import pandas as pd
import typer
from rich.console import Console
from rich.markup import escape
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn
from rich.table import Table

from sicontrol.inputs import InputError, InputWarning

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
                  help="Deep-RL longitudinal control at a signalised intersection.")
scenarios_app = typer.Typer(no_args_is_help=True, help="List, show and validate scenarios.")
app.add_typer(scenarios_app, name="scenarios")
rewards_app = typer.Typer(no_args_is_help=True, help="Show and plot the composite reward.")
app.add_typer(rewards_app, name="rewards")
data_app = typer.Typer(no_args_is_help=True, help="Import recordings into leader-follower pairs.")
app.add_typer(data_app, name="data")


# Off a terminal rich assumes 80 columns; summaries are wider than that.
console = Console(width=None if sys.stdout.isatty() else 160)
err_console = Console(stderr=True, width=None if sys.stderr.isatty() else 160)

RUNS_DIR = Path("runs")

RewardsOpt = Annotated[Optional[Path], typer.Option(
    "--rewards", help="rewards file (overrides the scenario's; default rewards.yaml)")]


def _fmt(v: object) -> str:
    if isinstance(v, (bool, np.bool_)):
        return "yes" if v else "-"
    if isinstance(v, (float, np.floating)):
        if np.isnan(v):
            return ""
        if np.isinf(v):
            return "inf"
        return f"{v:.3g}" if abs(v) < 1000 else f"{v:.0f}"
    return str(v)


def print_table(df: pd.DataFrame, title: str, max_rows: int = 40) -> None:
    table = Table(title=title, header_style="bold", show_lines=False)
    for col in df.columns:
        table.add_column(str(col), justify="right")
    for _, row in df.head(max_rows).iterrows():
        table.add_row(*[_fmt(v) for v in row.to_numpy()])
    console.print(table)
    if len(df) > max_rows:
        console.print(f"... {len(df) - max_rows} more rows (see the CSV)")


def progress_bar(description: str, unit: str = "steps") -> Progress:
    return Progress(TextColumn("[bold]{task.description}"), BarColumn(),
                    TextColumn("{task.completed}/{task.total} " + unit), TimeElapsedColumn(),
                    TimeRemainingColumn(), console=err_console, transient=True)


# -- scenarios -------------------------------------------------------------------------------
@scenarios_app.command("list")
def scenarios_list() -> None:
    """The shipped scenarios with their case counts."""
    from sicontrol.scenario import SCENARIO_DIR, load_cases

    table = Table(title=f"Scenarios in {SCENARIO_DIR}")
    for col in ("file", "name", "cases", "duration (s)", "leader", "signal"):
        table.add_column(col)
    for path in sorted(SCENARIO_DIR.rglob("*.yaml")):
        loaded = load_cases(path)
        s = loaded.scenario
        table.add_row(str(path.relative_to(SCENARIO_DIR)), s.name, str(len(loaded)),
                      f"{s.duration:g}" if s.duration else "mix", s.leader.kind if s.leader else "mix",
                      "dataset" if s.uses_dataset else "yes" if s.signal else "mix" if s.include else "no")
    console.print(table)


@scenarios_app.command("show")
def scenarios_show(file: Annotated[str, typer.Argument(help="scenario path or shipped name")]) -> None:
    """The expanded cases of a scenario as a table."""
    from sicontrol.scenario import load_cases

    loaded = load_cases(file)
    s, cases = loaded.scenario, loaded.cases
    rows = [{"case": c.index, **c.values, "leader seed": c.seed} for c in cases]
    print_table(pd.DataFrame(rows), f"{s.name}: {len(cases)} case(s)", max_rows=len(rows))


@scenarios_app.command("validate")
def scenarios_validate(files: Annotated[list[str], typer.Argument(help="scenario files")]) -> None:
    """Validate scenario files as eval would load them (cases, recordings, datasets, the rewards
    file); exits 2 at the first bad one."""
    from sicontrol.rewards import resolve_rewards
    from sicontrol.scenario import load_cases

    for f in files:
        loaded = load_cases(f)
        rewards = resolve_rewards(None, loaded.scenario)
        console.print(f"[green]ok[/green] {f}: {loaded.scenario.name}, {len(loaded)} case(s), "
                      f"{loaded.n_steps:,} steps at most, rewards {rewards.source}")


# -- rewards -------------------------------------------------------------------------------
@rewards_app.command("show")
def rewards_show(rewards: RewardsOpt = None) -> None:
    """The terms, weights and parameters of a rewards file."""
    from sicontrol.rewards import load_rewards

    config = load_rewards(rewards)
    table = Table(title=f"Composite reward: {config.source}")
    for col in ("term", "weight", "range of f", "parameters", "f"):
        table.add_column(col)
    for spec, weight, params in config.terms:
        lo, hi = spec.range_of(params)
        table.add_row(spec.name, f"{weight:g}", f"[{lo:g}, {hi:g}]",
                      ", ".join(f"{k}={v}" for k, v in params.model_dump().items()), spec.doc)
    console.print(table)
    console.print(f"at a collision (gap <= 0) only '{config.collision_term}' counts")


@rewards_app.command("plot")
def rewards_plot(rewards: RewardsOpt = None,
                 out: Annotated[Path, typer.Option("--out", help="PNG file")] = Path("rewards.png")
                 ) -> None:
    """Each term's shape over its input, like the paper's figures."""
    from sicontrol.plots import plot_reward_terms
    from sicontrol.rewards import load_rewards
    from sicontrol.runs import save_figure

    fig = plot_reward_terms(load_rewards(rewards))
    save_figure(out, fig)
    console.print(f"wrote {out}")


# -- data ----------------------------------------------------------------------------------
CorridorOpt = Annotated[Path, typer.Option("--corridor", help="corridor YAML")]
DatasetOut = Annotated[Path, typer.Option("--out", help="new dataset directory, e.g. data/pairs/NAME")]
SlimOpt = Annotated[bool, typer.Option(
    "--slim", help="keep only what simulation reads: no jerk or raw columns (datasets to ship)")]


def _report_dataset(table: pd.DataFrame, out: Path) -> None:
    counts = table.groupby(["split", "phase_on_arrival"]).size().unstack(fill_value=0)
    print_table(counts.reset_index(), f"{len(table)} pair(s) in {out}")
    console.print(f"duration: median {table['duration'].median():.1f} s, "
                  f"min {table['duration'].min():.1f} s; wrote {out}/")


@data_app.command("import-pneuma")
def data_import_pneuma(
    files: Annotated[list[Path], typer.Argument(help="raw pNEUMA files (.csv or .csv.gz)")],
    corridor: CorridorOpt, out: DatasetOut,
    skip_bad_rows: Annotated[bool, typer.Option(help="skip malformed lines and report them")] = False,
    slim: SlimOpt = False,
) -> None:
    """Project raw pNEUMA tracks onto a corridor, pair them, smooth them, split them 60/40."""
    from sicontrol.data.corridor import load_corridor
    from sicontrol.data.pairs import import_pneuma
    c = load_corridor(corridor)  # the import stages its output (data.pairs.staged_dir)
    table, bad = import_pneuma(files, c, out, skip_bad_rows, {"corridor_file": str(corridor)},
                               slim=slim)
    if len(bad):
        err_console.print(f"[yellow]warning:[/yellow] {bad.summary()}")
    _report_dataset(table, out)


@data_app.command("import-csv")
def data_import_csv(
    files: Annotated[list[Path], typer.Argument(help="long-format CSV files, a row per vehicle and sample")],
    corridor: CorridorOpt, out: DatasetOut,
    id_col: Annotated[str, typer.Option(help="vehicle id column")] = "id",
    time_col: Annotated[str, typer.Option(help="time column (s, see --time-scale)")] = "t",
    x_col: Annotated[str, typer.Option(help="position along the road")] = "x",
    lane_col: Annotated[Optional[str], typer.Option(help="lane column (names as in the corridor)")] = None,
    speed_col: Annotated[Optional[str], typer.Option(help="recorded speed, kept raw")] = None,
    accel_col: Annotated[Optional[str], typer.Option(help="recorded acceleration, kept raw")] = None,
    type_col: Annotated[Optional[str], typer.Option(help="vehicle type (filtered by the corridor)")] = None,
    time_scale: Annotated[float, typer.Option(help="time units to seconds (0.001 for ms)")] = 1.0,
    slim: SlimOpt = False,
) -> None:
    """Import long-format recordings (NGSIM, highD exports, your own) in road coordinates."""
    from sicontrol.data.corridor import load_corridor
    from sicontrol.data.pairs import import_long_csv
    c = load_corridor(corridor)  # the import stages its output (data.pairs.staged_dir)
    table = import_long_csv(files, c, out, id_col, time_col, x_col, lane_col, speed_col,
                            accel_col, type_col, time_scale, slim)
    _report_dataset(table, out)


# -- train ---------------------------------------------------------------------------------
@app.command("train")
def train_cmd(
    algo: Annotated[Optional[str], typer.Option("--algo", help=(
        "ddpg, sac or td3: algos/ALGO.yaml, a correction to the tuned IDM; or a shipped file by "
        "name, e.g. sac-pure (no base law)"))] = None,
    scenario: Annotated[Optional[str], typer.Option("--scenario", "-s", help="overrides the config's")] = None,
    rewards: RewardsOpt = None,
    config: Annotated[Optional[Path], typer.Option("--config", help="algorithm config YAML")] = None,
    timesteps: Annotated[Optional[int], typer.Option(help="decisions to train for")] = None,
    episodes: Annotated[Optional[int], typer.Option(help="episodes to train for")] = None,
    seed: Annotated[Optional[int], typer.Option(help="random seed")] = None,
    n_envs: Annotated[Optional[int], typer.Option("--n-envs", help="parallel environments")] = None,
    name: Annotated[Optional[str], typer.Option(help="run directory name under runs/")] = None,
    resume: Annotated[Optional[Path], typer.Option(help="continue this run directory")] = None,
) -> None:
    """Train a DDPG, SAC or TD3 agent; the run directory is never overwritten."""
    from sicontrol.runs import named_dir, new_run_dir
    from sicontrol.training.config import load_algo_config
    from sicontrol.training.run import Outcome, default_run_name, override, resume as resume_run, train

    if resume is not None:
        given = {"--algo": algo, "--scenario": scenario, "--rewards": rewards, "--config": config,
                 "--timesteps": timesteps, "--episodes": episodes, "--seed": seed,
                 "--n-envs": n_envs, "--name": name}
        extra = [option for option, value in given.items() if value is not None]
        if extra:
            raise InputError("--resume continues a run with the settings in its config.yaml; "
                             f"{', '.join(extra)} cannot be given with it", field=extra[0])

        def announce(state) -> None:
            console.print(f"no checkpoint yet: training {resume} from the start" if state is None
                          else f"resuming {resume} from decision {state['num_timesteps']}, "
                               f"episode {state['episodes']}")

        outcome = resume_run(resume, on_start=announce)
        run_dir = resume
    else:
        if (algo is None) == (config is None):
            raise InputError("give --algo (a shipped config) or --config FILE", field="--algo")
        if timesteps is not None and episodes is not None:
            raise InputError("give --timesteps or --episodes, not both", field="--timesteps")
        if episodes is not None and episodes < 1:
            raise InputError(f"must be at least 1 (got {episodes})", field="--episodes")
        cfg = load_algo_config(config if config is not None else algo)
        cfg = override(cfg, {"--scenario": ("scenario", scenario),
                             "--rewards": ("rewards", str(rewards) if rewards else None),
                             "--seed": ("seed", seed), "--n-envs": ("n_envs", n_envs),
                             "--timesteps": ("total_timesteps", timesteps),
                             "--episodes": ("total_timesteps",
                                            max(cfg.total_timesteps, 10**9) if episodes else None)})
        from sicontrol.training.config import check_training_inputs
        inputs = check_training_inputs(cfg)  # bad input fails before the run directory exists
        run_dir = new_run_dir(named_dir(RUNS_DIR, name, "--name") if name is not None else None,
                              RUNS_DIR, default_run_name(cfg))
        outcome = train(cfg, run_dir, max_episodes=episodes, inputs=inputs)
    if outcome is Outcome.ALREADY_FINISHED:
        console.print(f"already finished (nothing to resume): {run_dir}/model.zip")
    elif outcome is Outcome.FINISHED:
        console.print(f"finished: {run_dir}/model.zip")
    else:
        console.print(f"interrupted: checkpoint saved; continue with sictl train --resume {run_dir}")
        raise typer.Exit(130)


# -- eval ------------------------------------------------------------------------------------
@app.command("eval")
def eval_cmd(
    scenario: Annotated[str, typer.Option("--scenario", "-s", help="scenario path or shipped name")],
    controller: Annotated[str, typer.Option("--controller", "-c",
                                            help="controller spec, e.g. idm or idm:T=1.2,s0=3")] = "idm",
    out: Annotated[Optional[Path], typer.Option("--out", help="output directory (must be new)")] = None,
    plot: Annotated[bool, typer.Option("--plot", help="write a figure per case (first few)")] = False,
    plot_cases: Annotated[int, typer.Option(help="how many cases --plot draws")] = 6,
    rewards: RewardsOpt = None,
    model: Annotated[Optional[Path], typer.Option("--model", help="a training run directory")] = None,
) -> None:
    """Run a controller (or a trained model) on every case of a scenario; write trajectories.parquet
    and summary.csv."""
    from sicontrol.controllers import make_controller
    from sicontrol.evaluation import evaluate
    from sicontrol.metrics import shield_share
    from sicontrol.rewards import resolve_rewards
    from sicontrol.runs import StagedOutput, default_name, timestamp
    from sicontrol.scenario import load_cases

    loaded = load_cases(scenario)
    s = loaded.scenario
    if model is not None:
        from sicontrol.training.run import load_policy

        ctrl = load_policy(model)
        controller = ctrl.name
    else:
        ctrl = make_controller(controller)
    reward_config = resolve_rewards(rewards, s)
    n_cases = len(loaded)
    with StagedOutput(out, RUNS_DIR, default_name("eval", s.name, controller.split(":")[0],
                                                   timestamp())) as stage, \
            progress_bar(f"{s.name} × {n_cases} case(s)") as bar:
        task = bar.add_task(f"{s.name} × {n_cases} case(s)", total=loaded.n_steps)
        result = evaluate(loaded, ctrl, stage.work, rewards=reward_config, plot=plot,
                          plot_cases=plot_cases,
                          progress=lambda k, n: bar.update(task, completed=k, total=n))
    out_dir = stage.path
    from sicontrol.metrics import RESEARCH_COLUMNS

    cols = [c for c in result.summary.columns
            if not c.startswith("return_") and c not in RESEARCH_COLUMNS]
    print_table(result.summary[cols], f"{s.name} · {controller}")
    print_table(result.summary[["case", *RESEARCH_COLUMNS]],
                f"{s.name} · {controller}: energy, mobility, surrogate safety")
    sm = result.summary
    console.print(f"{len(sm)} case(s): {int(sm['collision'].sum())} collision(s), "
                  f"{int(sm['red_violation'].sum())} red violation(s), "
                  f"shield active in {shield_share(sm['shield_steps'], sm['steps']):.2%} of steps")
    console.print(f"wrote {out_dir}/")


# -- sweep ---------------------------------------------------------------------------------
def build_controllers(models: list[Path] | None, controllers: list[str] | None):
    """Controllers by spec and trained runs, in the order given."""
    from sicontrol.controllers import make_controller
    from sicontrol.training.run import load_policy

    out = [make_controller(c) for c in controllers or []]
    for run in models or []:
        out.append(load_policy(run))
    if not out:
        out = [make_controller("idm")]
    return out


ALGOS = ("ddpg", "sac", "td3")


@app.command("sweep", context_settings={"allow_interspersed_args": True})
def sweep_cmd(
    targets: Annotated[list[str], typer.Argument(
        help="a scenario with a grid (path or shipped name), or 'train' for a training grid")],
    model: Annotated[Optional[list[Path]], typer.Option(
        "--model", help="a training run (repeatable); for 'results', a run shown beside the grid")] = None,
    controller: Annotated[Optional[list[str]], typer.Option("--controller", "-c",
                                                            help="controller spec (repeatable)")] = None,
    out: Annotated[Optional[Path], typer.Option("--out", help="output directory (must be new)")] = None,
    rewards: Annotated[Optional[list[Path]], typer.Option(
        "--rewards", help="rewards file; for 'train', each one is a variant (repeatable)")] = None,
    algo: Annotated[Optional[list[str]], typer.Option(
        "--algo", help="train: ddpg sac td3 (algos/ALGO.yaml unless --config)")] = None,
    seeds: Annotated[str, typer.Option(help="train: seeds, e.g. 0-4 or 0,2")] = "0",
    config: Annotated[Optional[list[Path]], typer.Option("--config", help="train: config variants")] = None,
    scenario: Annotated[Optional[str], typer.Option("--scenario", "-s", help="train: scenario")] = None,
    timesteps: Annotated[Optional[int], typer.Option(help="train: decisions per run")] = None,
    backend: Annotated[str, typer.Option(help="train: local or ray")] = "local",
    workers: Annotated[int, typer.Option(help="train: parallel runs")] = 2,
    address: Annotated[Optional[str], typer.Option(help="train: Ray cluster address")] = None,
    name: Annotated[Optional[str], typer.Option(help="train: grid name under runs/")] = None,
) -> None:
    """Sweep a scenario's grid for several controllers and models side by side, train a grid
    of algorithms x seeds (x config and rewards variants) and compare them ('train'), or write the
    results page of a trained grid ('results GRID --out FILE')."""
    if workers < 1:
        raise InputError(f"must be at least 1 (got {workers})", field="--workers")
    if targets[0] == "train":
        extra = [t for t in targets[1:]]
        algos = [a for spec in (algo or []) + extra for a in spec.split(",") if a]
        bad = [a for a in algos if a not in ALGOS]
        if bad or not algos:
            raise InputError(f"expected algorithms among {', '.join(ALGOS)}, got {bad or 'none'}",
                             field="--algo")
        _train_grid(algos, seeds, config, rewards, scenario, timesteps, backend, workers, address, name)
        return
    if targets[0] == "results":
        if len(targets) != 2:
            raise InputError("give the grid directory: sictl sweep results runs/<grid> --out FILE",
                             field="GRID")
        _results_page(Path(targets[1]), out, model or [])
        return
    if len(targets) > 1:
        raise InputError(f"one scenario at a time (got {targets})", field="SCENARIO")
    _sweep_scenario(targets[0], model, controller, out, rewards[0] if rewards else None)


def _sweep_scenario(scenario, model, controller, out, rewards) -> None:
    from sicontrol.evaluation import resolved_config
    from sicontrol.rewards import resolve_rewards
    from sicontrol.runs import StagedOutput, default_name, timestamp
    from sicontrol.scenario import load_cases
    from sicontrol.sweep import sweep, write_sweep

    loaded = load_cases(scenario)
    s = loaded.scenario
    ctrls = build_controllers(model, controller)
    reward_config = resolve_rewards(rewards, s)
    with StagedOutput(out, RUNS_DIR, default_name("sweep", s.name, timestamp())) as stage:
        with err_console.status("sweeping") as status:
            result = sweep(loaded, ctrls, reward_config,
                           progress=lambda n: status.update(f"{s.name}: {n}"))
        write_sweep(result, stage.work, s, resolved_config(
            s, {"controllers": [c.name for c in ctrls], "rewards": reward_config.to_dict()}))
    out_dir = stage.path
    print_table(result.totals, f"{s.name}: totals per controller")
    console.print(f"wrote {out_dir}/ (summary.csv, totals.csv, trajectories.parquet, matrix.png)")


def _train_grid(algos, seeds, configs, rewards, scenario, timesteps, backend, workers, address,
                name) -> None:
    from sicontrol.experiments.training_grid import (STOPPED, GridTask, aggregate, parse_seeds,
                                                     reference_rows, run_grid, wide_table)
    from sicontrol.runs import named_dir, timestamp, write_csv, write_yaml
    from sicontrol.training.config import check_training_inputs, load_algo_config
    from sicontrol.training.run import override

    grid_dir = named_dir(RUNS_DIR, name, "--name") if name is not None else \
        RUNS_DIR / f"grid-{timestamp()}"
    variants: list[tuple[str, str | None, str | None]] = []
    for c in configs or [None]:
        for r in rewards or [None]:
            label = "-".join(p.stem for p in (c, r) if p is not None) or "default"
            variants.append((label, str(c) if c else None, str(r) if r else None))
    tasks = []
    for a in algos:
        for label, cfg, rw in variants:
            loaded = load_algo_config(cfg if cfg is not None else a)
            if loaded.algo != a:
                continue
            # Bad input fails before anything runs.
            check_training_inputs(override(loaded, {"--scenario": ("scenario", scenario),
                                                    "--rewards": ("rewards", rw),
                                                    "--timesteps": ("total_timesteps", timesteps)}))
            for seed in parse_seeds(seeds):
                override(loaded, {"--seeds": ("seed", seed), "--timesteps": ("total_timesteps", timesteps),
                                  "--scenario": ("scenario", scenario), "--rewards": ("rewards", rw)})
                tasks.append(GridTask(str(grid_dir), a, seed, label, cfg, rw, scenario, timesteps))
    if not tasks:
        raise InputError("no run in the grid (do the --config files match the --algo list?)",
                         field="--config")
    grid_dir.mkdir(parents=True, exist_ok=True)
    write_yaml(grid_dir / "grid.yaml", {"tasks": [t.__dict__ for t in tasks], "backend": backend})
    console.print(f"grid {grid_dir}: {len(tasks)} run(s) on {backend} with {workers} worker(s)")

    def report(r: dict) -> None:
        tag = f"{r['algo']}-{r['variant']}-seed{r['seed']}"
        if r["status"] == "failed":
            err_console.print(f"[red]failed[/red] {tag}: {r.get('error')}")
        else:
            console.print(f"{r['status']}: {tag}")

    signalled: list[bool] = []

    def stopping() -> None:
        signalled.append(True)
        err_console.print("stopping: runs in training save a checkpoint, a run being evaluated "
                          "finishes, queued runs do not start")

    results = run_grid(tasks, backend, workers, address, on_result=report, on_stop=stopping)
    stopped = [r for r in results if r["status"] in STOPPED]
    if stopped or signalled:
        done = sum(r["status"] not in STOPPED + ("failed",) for r in results)
        console.print(f"interrupted: {done} of {len(results)} run(s) finished, "
                      f"{len(results) - done} not; run the same command again to go on")
        raise typer.Exit(130)
    from sicontrol.experiments.results import build_page, load_grid
    references = reference_rows()
    # the finished runs as the page reads them (a run evaluated by older code measured anew)
    loaded = load_grid(grid_dir)
    agg = aggregate(loaded + references)
    if not agg.empty:
        write_csv(grid_dir / "aggregate.csv", agg)
        wide = wide_table(agg)
        write_csv(grid_dir / "aggregate_wide.csv", wide)
        print_table(wide, f"{grid_dir.name}: mean [95% bootstrap CI] and IQM over seeds",
                    max_rows=len(wide))
    page = build_page(grid_dir, grid_dir / "report.md", loaded, references)
    failed = [r for r in results if r["status"] == "failed"]
    console.print(f"{len(results) - len(failed)} of {len(results)} run(s) finished; "
                  f"results in {grid_dir}/aggregate.csv and {page}")
    if failed:
        raise typer.Exit(1)


def _results_page(grid_dir: Path, out: Path | None, arms: list[Path]) -> None:
    from sicontrol.experiments.results import build_page, load_grid
    from sicontrol.training.run import load_policy

    if out is None:
        raise InputError("give the page to write: --out docs/results.md", field="--out")
    for arm in arms:
        load_policy(arm)  # a run beside the grid must be a finished training run: exit 2 if not
    command = " ".join(["sictl sweep results", str(grid_dir), "--out", str(out)]
                       + [f"--model {a}" for a in arms])
    with progress_bar("runs evaluated by older code", unit="runs") as bar:
        task = bar.add_task("measuring anew", total=None, visible=False)
        results = load_grid(grid_dir, progress=lambda done, total: bar.update(
            task, completed=done, total=total, visible=True))
    with err_console.status(f"measuring IDM and the grid's statistics for {out}"):
        page = build_page(grid_dir, out, results, command=command, arms=arms)
    console.print(f"wrote {page}")


# -- report --------------------------------------------------------------------------------
@app.command("report")
def report_cmd(
    sources: Annotated[Optional[list[Path]], typer.Argument(help="training runs, eval or sweep dirs")] = None,
    human: Annotated[bool, typer.Option("--human", help="add the recorded human followers")] = False,
    baseline: Annotated[Optional[list[str]], typer.Option(
        "--baseline", help="controller spec, e.g. idm: shown with the scenario's shield and without it "
        "(idm:shield=off); idm:shield=on or idm:shield=off for one of the two")] = None,
    scenario: Annotated[str, typer.Option("--scenario", "-s",
                                          help="where runs and baselines are evaluated")] = "pairs_test",
    case: Annotated[Optional[list[int]], typer.Option("--case", help="cases to draw (default 3)")] = None,
    out: Annotated[Optional[Path], typer.Option("--out", help="output directory (must be new)")] = None,
) -> None:
    """ECDFs, trajectories, a time-space diagram, training curves and the paper's measures."""
    from sicontrol.controllers import make_controller, with_bare_baselines
    from sicontrol.inputs import read_yaml
    from sicontrol.report import Source, build_report, cases_of_run, check_cases
    from sicontrol.rollout import rollout
    from sicontrol.runs import StagedOutput, default_name, timestamp
    from sicontrol.scenario import load_cases
    from sicontrol.training.run import load_policy

    loaded = load_cases(scenario)
    s, cases = loaded.scenario, loaded.cases
    # Every source is read and every model loaded before any rollout, so bad input fails first.
    results = []
    for src in sources or []:
        cfg_file = src / "config.yaml"
        if not cfg_file.is_file():
            raise InputError("not a run, eval or sweep directory (no config.yaml)", file=src)
        cfg, _ = read_yaml(cfg_file)
        if not isinstance(cfg, dict):
            raise InputError("not a run, eval or sweep config (truncated?)", file=cfg_file)
        if "algorithm" not in cfg and not (src / "trajectories.parquet").exists():
            raise InputError("no trajectories.parquet and no training config", file=src)
        results.append((src, cfg, load_policy(src) if "algorithm" in cfg else None))
    if not results and not baseline and not human:
        raise InputError("nothing to report: give run/eval directories, --human or --baseline",
                         field="sources")
    if case and (not results or results[0][2] is not None):
        # The first source is evaluated on the scenario: refuse unknown cases before any rollout.
        check_cases(case, [c.index for c in cases])

    def run_on_scenario(ctrl) -> pd.DataFrame:
        return rollout(cases, ctrl).trajectories

    with StagedOutput(out, RUNS_DIR, default_name("report", s.name, timestamp())) as stage:
        found: list[Source] = []
        for src, cfg, policy in results:
            if policy is not None:
                progress = _read_table(src / "progress.csv", pd.read_csv) \
                    if (src / "progress.csv").exists() else None
                found.append(Source(f"{policy.config.algo}:{src.name}", run_on_scenario(policy),
                                    progress, cases=cases))
                continue
            traj = _read_table(src / "trajectories.parquet", pd.read_parquet)
            src_cases = cases_of_run(cfg)
            if "controller" in traj:
                for name, part in traj.groupby("controller", sort=False):
                    found.append(Source(str(name), part.drop(columns="controller"), cases=src_cases))
            else:
                found.append(Source(str(cfg.get("controller", src.name)), traj, cases=src_cases))
        for spec in with_bare_baselines(baseline or []):
            found.append(Source(spec, run_on_scenario(make_controller(spec)), cases=cases))
        if human:
            found.append(Source("human", run_on_scenario(make_controller("human")), cases=cases))
        build_report(found, stage.work, s.name, case)
        table = pd.read_csv(stage.work / "measures.csv")
        research = stage.work / "research_measures.csv"
        research_table = pd.read_csv(research) if research.exists() else None
    print_table(table, f"{s.name}: the paper's measures")
    if research_table is not None:
        print_table(research_table, f"{s.name}: energy, mobility and surrogate safety")
    console.print(f"wrote {stage.path / 'report.md'}")


def _read_table(path: Path, read) -> pd.DataFrame:
    """A results table (parquet, CSV) a command reads back; an unreadable one is an InputError."""
    try:
        return read(path)
    except Exception as exc:  # noqa: BLE001 - pyarrow and pandas raise many kinds
        raise InputError(f"cannot read it (truncated or corrupt?): {type(exc).__name__}: {exc}",
                         file=path) from None


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """An InputWarning as one `warning:` line on stderr; other warnings as Python shows them."""
    if issubclass(category, InputWarning):
        err_console.print(f"[bold yellow]warning:[/bold yellow] {escape(str(message))}",
                          highlight=False, soft_wrap=True)
    else:
        _default_showwarning(message, category, filename, lineno, file, line)


_default_showwarning = warnings.showwarning


def main() -> None:
    """Console entry point: bad input is one clear message and exit code 2, never a traceback."""
    warnings.showwarning = _show_warning
    try:
        app()
    except InputError as exc:
        # escape: a message quoting "[lo, hi]" is text, not rich markup.
        err_console.print(f"[bold red]error:[/bold red] {escape(str(exc))}", highlight=False,
                          soft_wrap=True)
        sys.exit(2)
    except OSError as exc:  # the file system refused: one line naming the file, not a traceback
        where = f"{exc.filename}: " if exc.filename else ""
        err_console.print(f"[bold red]error:[/bold red] {escape(where + str(exc.strerror or exc))}",
                          highlight=False, soft_wrap=True)
        sys.exit(2)
    finally:
        warnings.showwarning = _default_showwarning


if __name__ == "__main__":
    main()
