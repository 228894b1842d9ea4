"""Training configuration: the algorithm YAML files in algos/, validated like scenarios."""

from __future__ import annotations

import inspect
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

from pydantic import (Field, PositiveFloat, PositiveInt, ValidationError, ValidationInfo,
                      field_validator, model_validator)

from sicontrol.inputs import MAX_ACCEL, MAX_GAIN, MAX_TIME, FileModel, InputError, Seed, \
    StrictModel, finite_tree, format_loc, load_model, validation_to_input_error, warn_input
from sicontrol.loop import (ActionSpan, ObservationSpec, Residual, check_action_span,
                            observation_size)

if TYPE_CHECKING:
    from sicontrol.rewards import RewardConfig
    from sicontrol.scenario import ScenarioCases

ALGOS_DIR = Path(__file__).resolve().parent.parent.parent / "algos"


class Hyperparameters(StrictModel):
    actor_learning_rate: float = Field(gt=0, le=1, description="Adam learning rate of the actor")
    critic_learning_rate: float = Field(gt=0, le=1, description="Adam learning rate of the critic(s)")
    gamma: float = Field(gt=0, le=1, description="discount per decision")
    batch_size: PositiveInt
    tau: float = Field(gt=0, le=1, description="soft target update rate")
    buffer_size: PositiveInt
    net_arch: list[PositiveInt] = Field(min_length=1, description="hidden layers of actor and critic")
    learning_starts: int = Field(1000, ge=0, description="decisions before the first update")
    train_freq: PositiveInt = Field(1, description="decisions between updates")
    gradient_steps: PositiveInt = Field(1, description="gradient steps per update")
    final_learning_rate_fraction: float = Field(
        1.0, ge=0, le=1, description="the actor and critic learning rates fall linearly over "
        "total_timesteps to this fraction of their values; 1: constant (the paper)")

    @model_validator(mode="after")
    def _batch(self) -> Hyperparameters:
        if self.batch_size > self.buffer_size:
            raise ValueError(f"batch_size: {self.batch_size:,} is larger than buffer_size "
                             f"{self.buffer_size:,}: a batch is drawn from the buffer")
        return self


class NoiseSchedule(StrictModel):
    """Gaussian exploration whose variance decays per decision (paper Tables 2 and 3): DDPG and TD3
    act on it; for SAC it is added to the action sampled from the policy (the paper's algorithm 2:
    a = pi(a|s) + eps)."""

    initial_variance: float = Field(gt=0, le=MAX_ACCEL**2, description="(m/s^2)^2; paper 3")
    decay: float = Field(ge=0, lt=1, description="var_k = var_0 (1 - decay)^k per decision; paper 0.0005")
    min_variance: float = Field(0.0, ge=0, le=MAX_ACCEL**2, description="floor (m/s^2)^2")


class Entropy(StrictModel):
    """SAC's automatic temperature tuning."""

    initial_log_alpha: float = Field(ge=-20, le=20, description="ln of the initial temperature "
                                     "(paper: -2)")
    target_entropy: float = Field(ge=-100, le=100, description="paper -2")
    learning_rate: float = Field(gt=0, le=1, description="temperature Adam learning rate; paper 1e-3")


class Smoothness(StrictModel):
    """An action-smoothness regulariser on the actor's loss (CAPS, Mysore et al. 2021;
    training/algorithms.py): weights on the mean distance between the deterministic actions of
    consecutive states (temporal) and of nearby states (spatial), in normalised action units."""

    temporal: float = Field(0.0, ge=0, le=100, description="weight of ||mu(s) - mu(s')||")
    spatial: float = Field(0.0, ge=0, le=100, description="weight of ||mu(s) - mu(s + e)||")
    spatial_sd: float = Field(0.05, gt=0, le=2, description=(
        "standard deviation of e, in observation units (features are at most 2)"))


class TrainingLimits(StrictModel):
    """How large the networks and the replay buffer may be; refused before anything is built."""

    max_parameters: PositiveInt = Field(10_000_000, description="weights of one network")
    max_buffer_size: PositiveInt = Field(10_000_000, description=(
        "replay buffer transitions (about 90 bytes each)"))


VALIDATION_SCENARIOS = ("validation/pairs_validation", "validation/signal_matrix_validation",
                        "validation/hard_brake_validation", "validation/ou_validation")


class Selection(StrictModel):
    """Model selection on validation scenarios during training (training/selection.py)."""

    every: PositiveInt = Field(2500, description="decisions between evaluations (and one at the end)")
    scenarios: list[str] = Field(default_factory=lambda: list(VALIDATION_SCENARIOS), min_length=1,
                                 description="validation scenarios (paths or shipped names)")
    keep_all: bool = Field(False, description=(
        "also keep every evaluated policy, as candidates/<decisions>.zip (0.1-0.3 MB each), to "
        "study selection afterwards (benchmarks/selection_oracle.py)"))
    pace: bool = Field(False, description=(
        "also hold the validation scenarios whose every case must cross to the pace bar (a mean "
        "delay at most competence.PACE = 10 % above bare IDM's): a failed check like any other"))
    trained_only: bool = Field(False, description=(
        "evaluate only policies whose actor has taken a gradient step (after learning_starts "
        "decisions), so that the kept policy is a trained one unless training ends first (the "
        "end is always evaluated): before it the actor is its random initialisation, which on "
        "a residual action drives as the base law"))
    bars: dict[str, str] = Field(default_factory=dict, description=(
        "the test scenario (hard_brake, signal_matrix, ou_leader or pairs_test) whose bars each "
        "of your own validation scenarios is held to, as {scenario: test scenario}, each key as "
        "written in scenarios: hard_brake's add the gap, the limits and the comfort bar, "
        "signal_matrix's that every case crosses (and the pace; only with a signal); the "
        "shipped validation scenarios are held to the ones they vary"))

    @field_validator("bars")
    @classmethod
    def _bars(cls, bars: dict[str, str], info: ValidationInfo) -> dict[str, str]:
        from sicontrol.experiments.competence import TEST_SCENARIOS

        if "scenarios" not in info.data:  # refused itself: one error, not two
            return bars
        scenarios = info.data["scenarios"]
        for name, test in bars.items():
            if name not in scenarios:
                raise ValueError(f"'{name}' is not one of selection.scenarios "
                                 f"({', '.join(scenarios)})")
            if test not in TEST_SCENARIOS:
                raise ValueError(f"'{name}': '{test}' is not a test scenario; expected one of "
                                 f"{', '.join(TEST_SCENARIOS)}")
        return bars


class AlgoConfig(FileModel):
    """An algorithm file: what to train, on which scenario and rewards, and how."""

    algo: Literal["ddpg", "sac", "td3"]
    description: str = ""
    scenario: str = Field("training", description="scenario path or shipped name")
    rewards: str | None = Field(None, description="rewards file (default: the scenario's, else rewards.yaml)")
    decision_interval: PositiveFloat = Field(0.04, le=MAX_TIME, description=(
        "s between decisions, a multiple of the scenario's dt; the action is held"))
    total_timesteps: PositiveInt = Field(description="decisions to train for")
    total_episodes: PositiveInt | None = Field(
        None, description="end training after this many episodes (or at total_timesteps, if sooner)")
    seed: int = Field(0, ge=0, le=2**32 - 1, description="seeds every generator of the run")
    checkpoint_every: PositiveInt = Field(10000, description="decisions between checkpoints")
    n_envs: PositiveInt = Field(1, le=1024)
    reward_scale: PositiveFloat = Field(1.0, le=MAX_GAIN, description="the learner sees reward x this")
    max_change: float | None = Field(None, gt=0, le=MAX_ACCEL, description=(
        "act on the change of acceleration per decision (m/s^2), not on it"))
    action_span: ActionSpan = Field("limits", description=(
        "with max_change: 'limits' (u x max_change, clipped to [a_min, a_max]) or 'effective' "
        "(u spans linearly the changes that take effect over the decision; docs/model.md)"))
    residual: Residual | None = Field(None, description=(
        "act on a bounded correction to a car-following law ({base: idm, span: 1.0}; the "
        "correction changes by up to max_change per decision; docs/model.md); null: off"))
    observation: ObservationSpec = Field(default_factory=ObservationSpec)
    selection: Selection | None = Field(
        default_factory=Selection, description="keep the best policy on validation scenarios as "
        "model.zip; null: model.zip is the last policy")
    hyperparameters: Hyperparameters
    noise: NoiseSchedule | None = None
    entropy: Entropy | None = None
    smoothness: Smoothness | None = Field(None, description="action-smoothness regulariser (CAPS); "
                                          "null: none")
    pre_tanh_penalty: float = Field(0.0, ge=0, le=100, description=(
        "weight of mean x^2 in the actor's loss, x its output before the tanh squash (SAC: the "
        "Gaussian's mean): keeps a deterministic actor off the action's bound, where tanh' ~ 0 "
        "scales the critic's gradient down (docs/training.md); 0: off"))
    sb3: dict[str, Any] = Field(default_factory=dict, description="other stable-baselines3 arguments")
    limits: TrainingLimits = Field(default_factory=TrainingLimits)

    @model_validator(mode="after")
    def _algo_parts(self) -> AlgoConfig:
        if self.algo != "sac" and self.entropy is not None:
            raise ValueError(f"entropy: only SAC has a temperature, not {self.algo}")
        check_action_span(self.action_span, self.max_change, self.residual)
        bad = finite_tree(self.sb3)
        if bad is not None:
            raise ValueError(f"sb3.{format_loc(bad[0])}: must be a finite number (got {bad[1]})")
        n_steps = self.sb3.get("n_steps", 1)
        if self.smoothness is not None and self.smoothness.temporal > 0 and n_steps != 1:
            # an n-step replay buffer hands back s_{t+n} as the next state: the term would
            # compare actions n decisions apart, not consecutive ones
            raise ValueError(f"smoothness.temporal: compares the actions of consecutive states; "
                             f"with sb3.n_steps {n_steps} the replay's next state is {n_steps} "
                             "decisions ahead: set temporal 0 or drop n_steps")
        h, lim = self.hyperparameters, self.limits
        if h.buffer_size > lim.max_buffer_size:
            raise ValueError(f"hyperparameters.buffer_size: {h.buffer_size:,} transitions (about "
                             f"{h.buffer_size * 90 / 2**30:,.1f} GiB) exceed limits.max_buffer_size "
                             f"({lim.max_buffer_size:,}); set limits.max_buffer_size to allow more")
        size = network_parameters(h.net_arch, observation_size(self.observation, self.residual) + 1)
        if size > lim.max_parameters:
            raise ValueError(f"hyperparameters.net_arch: about {size:,} weights per network "
                             f"(layers {h.net_arch}) exceed limits.max_parameters "
                             f"({lim.max_parameters:,}); set limits.max_parameters to allow more")
        return self


def network_parameters(layers: list[int], n_in: int, n_out: int = 1) -> int:
    """Weights and biases of a fully connected network n_in -> layers -> n_out (the critic's
    input is the observation and the action)."""
    sizes = [n_in, *layers, n_out]
    return sum((a + 1) * b for a, b in zip(sizes[:-1], sizes[1:]))


# Arguments sicontrol sets itself; a file may not pass them through `sb3`.
_OWN = {"policy", "env", "learning_rate", "buffer_size", "learning_starts", "batch_size", "tau",
        "gamma", "train_freq", "gradient_steps", "action_noise", "policy_kwargs", "seed",
        "tensorboard_log", "verbose", "ent_coef", "target_entropy", "device", "_init_setup_model"}


def resolve_algo_path(name: str | Path) -> Path:
    p = Path(name)
    if p.exists():
        return p
    for candidate in (ALGOS_DIR / f"{p.name}", ALGOS_DIR / f"{p.name}.yaml"):
        if candidate.exists():
            return candidate
    raise InputError(f"no such algorithm config (nor a shipped one in {ALGOS_DIR})", file=name)


def load_algo_config(name: str | Path) -> AlgoConfig:
    """Load an algos/*.yaml; unknown stable-baselines3 arguments are errors too."""
    from sicontrol.training.algorithms import algorithm_class

    path = resolve_algo_path(name)
    config = load_model(path, AlgoConfig)
    cls = algorithm_class(config.algo)
    # Our subclasses take *args/**kwargs on to stable-baselines3: the first explicit signature
    # up the MRO (DDPG's, TD3's or SAC's) is what may be passed through.
    params: set[str] = set()
    for klass in cls.__mro__:
        if "__init__" in vars(klass):
            names = set(inspect.signature(klass.__init__).parameters)
            params |= names
            if "policy" in names:
                break
    allowed = params - _OWN - {"self", "args", "kwargs", "critic_learning_rate",
                               "entropy_learning_rate", "smoothness",
                               "pre_tanh_penalty"}
    for key in config.sb3:
        if key not in allowed:
            raise InputError(f"not a {config.algo.upper()} argument sicontrol passes through "
                             f"(allowed: {', '.join(sorted(allowed))})", file=path,
                             field=f"sb3.{key}", line=config.line_of("sb3", key))
    return config


@dataclass(frozen=True)
class TrainingInputs:
    """What a training run reads, loaded and checked together before a run directory exists."""

    config: AlgoConfig
    scenario: ScenarioCases
    rewards: RewardConfig


def check_training_inputs(config: AlgoConfig) -> TrainingInputs:
    """Load the config's scenario and rewards, naming the algo file and field when either is
    missing, and check what only the pair can tell: the decision interval is a whole number of
    physics steps; learning starts before the run ends (else a warning)."""
    from sicontrol.rewards import resolve_rewards
    from sicontrol.scenario import load_cases, resolve_scenario_path

    def here(field: str, message: str) -> InputError:
        return InputError(message, file=config.source, field=field, line=config.line_of(field))

    try:
        resolve_scenario_path(config.scenario)
    except InputError as exc:
        raise here("scenario", f"'{config.scenario}': {exc.message}") from None
    cases = load_cases(config.scenario)
    if config.rewards is not None:
        try:
            rewards = resolve_rewards(config.rewards, cases.scenario)
        except InputError as exc:
            if exc.file is not None and Path(exc.file).name == Path(config.rewards).name \
                    and exc.field is None:
                raise here("rewards", f"'{config.rewards}': {exc.message}") from None
            raise
    else:
        rewards = resolve_rewards(None, cases.scenario)
    dt = cases.dt
    steps = config.decision_interval / dt
    if abs(steps - round(steps)) > 1e-6 * max(steps, 1.0) or round(steps) < 1:
        lower, upper = max(1, int(steps)) * dt, (max(1, int(steps)) + 1) * dt
        raise here("decision_interval", f"{config.decision_interval:g} s is not a whole number of "
                   f"the scenario's physics steps (dt {dt:g} s, here {steps:g} steps); use e.g. "
                   f"{lower:g} or {upper:g}")
    h = config.hyperparameters
    if h.learning_starts >= config.total_timesteps:
        warn_input(f"{h.learning_starts:,} >= total_timesteps {config.total_timesteps:,}: no "
                   f"gradient step will be taken, the saved policy is its random initialisation",
                   file=config.source, field="hyperparameters.learning_starts",
                   line=config.line_of("hyperparameters", "learning_starts"))
    if h.final_learning_rate_fraction < 1 and config.total_episodes is not None:
        warn_input(f"the rates fall over total_timesteps ({config.total_timesteps:,} decisions), "
                   f"not over total_episodes ({config.total_episodes:,}): a run that the episodes "
                   f"end sooner stops before its rates are down",
                   file=config.source, field="hyperparameters.final_learning_rate_fraction",
                   line=config.line_of("hyperparameters", "final_learning_rate_fraction"))
    sm = config.smoothness
    if sm is not None and sm.temporal == 0 and sm.spatial == 0:
        warn_input("both weights are 0 (the default): the regulariser is off, as with "
                   "`smoothness: null`; set `temporal` or `spatial` above 0 to use it",
                   file=config.source, field="smoothness", line=config.line_of("smoothness"))
    return TrainingInputs(config, cases, rewards)
