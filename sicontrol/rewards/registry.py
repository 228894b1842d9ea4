"""The reward registry: terms registered by name, and the composite built from a rewards file.

A term is a pure function `f(tr: Transition, p: Params) -> (N,) array` (or a scalar, the same
for every case) registered with
`@register_term(name, Params, bounds=(lo, hi))`; rewards.yaml names it, with a weight and every
parameter of `Params`. Extra terms can live in the user's own module, listed under `imports:`.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from sicontrol.inputs import Gain, InputError, StrictModel, node_line, read_yaml, \
    validation_to_input_error, warn_input
from sicontrol.simulator import Transition

DEFAULT_REWARDS = Path(__file__).resolve().parent.parent.parent / "rewards.yaml"


class TermParams(BaseModel):
    """Base of a term's parameters: every field is required in rewards.yaml, none unknown, every
    float finite."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


@dataclass(frozen=True)
class TermSpec:
    name: str
    fn: Callable[[Transition, Any], np.ndarray]
    params: type[TermParams]
    bounds: tuple[float, float] | Callable[[Any], tuple[float, float]]
    doc: str

    def range_of(self, params: TermParams) -> tuple[float, float]:
        """The range of f (before weighting) under these parameters."""
        return self.bounds(params) if callable(self.bounds) else self.bounds

    def values(self, tr: Transition, params: TermParams) -> np.ndarray:
        """The term's f for every case of `tr`, as an (N,) array (a scalar result broadcast)."""
        value = self.fn(tr, params)
        return np.full(tr.active.shape, float(value)) if np.ndim(value) == 0 else value


TERMS: dict[str, TermSpec] = {}


def register_term(name: str, params: type[TermParams],
                  bounds: tuple[float, float] | Callable[[Any], tuple[float, float]]):
    """Register `fn` as reward term `name`; `bounds` is its documented range (before weighting),
    or a function of the term's parameters that gives it."""

    def wrap(fn: Callable[[Transition, Any], np.ndarray]):
        TERMS[name] = TermSpec(name, fn, params, bounds, (fn.__doc__ or "").strip().split("\n")[0])
        return fn

    return wrap


class TermEntry(StrictModel):
    weight: Gain = Field(description="w_i; 0 switches the term off")
    params: dict[str, Any] = Field(default_factory=dict)


class RewardsFile(StrictModel):
    """rewards.yaml: the composite reward."""

    description: str = ""
    imports: list[str] = Field(default_factory=list, description="modules or .py files with terms")
    collision_term: str = Field("collision", description="the term that alone counts when gap <= 0")
    terms: dict[str, TermEntry]


@dataclass
class RewardConfig:
    """A validated composite: term specs with their weights and parameter objects."""

    terms: list[tuple[TermSpec, float, TermParams]]
    collision_term: str
    source: Path | None = None

    def to_dict(self) -> dict[str, Any]:
        return {"source": str(self.source) if self.source else None,
                "collision_term": self.collision_term,
                "terms": {spec.name: {"weight": w, "params": p.model_dump()}
                          for spec, w, p in self.terms}}


def _import_terms(spec: str, base: Path) -> None:
    path = (base / spec) if spec.endswith(".py") else None
    if path is not None:
        if not path.exists():
            raise FileNotFoundError(path)
        mod_spec = importlib.util.spec_from_file_location(f"sicontrol_user_terms_{path.stem}", path)
        module = importlib.util.module_from_spec(mod_spec)
        sys.modules[mod_spec.name] = module
        mod_spec.loader.exec_module(module)
    else:
        importlib.import_module(spec)


def parse_rewards(data: dict[str, Any], file: Path | None = None, root=None) -> RewardConfig:
    """Validate a rewards mapping (as read from YAML) into a RewardConfig."""
    import sicontrol.rewards.terms  # noqa: F401 - registers the built-in terms

    try:
        model = RewardsFile.model_validate(data)
    except ValidationError as exc:
        raise validation_to_input_error(exc, file, root, data) from None
    base = file.parent if file else Path.cwd()
    for i, imp in enumerate(model.imports):
        try:
            _import_terms(imp, base)
        except Exception as exc:  # noqa: BLE001 - a user's module failing to import is bad input
            raise InputError(f"cannot import '{imp}': {exc}", file=file, field=f"imports.{i}",
                             line=node_line(root, ["imports", i])) from None
    terms, validated = [], {}
    for name, entry in model.terms.items():
        loc = ["terms", name]
        if name not in TERMS:
            raise InputError(f"unknown term '{name}'; registered terms: {', '.join(sorted(TERMS))}",
                             file=file, field=".".join(loc), line=node_line(root, loc))
        spec = TERMS[name]
        try:
            params = spec.params.model_validate(entry.params)
        except ValidationError as exc:
            raw = (data.get("terms") or {}).get(name) or {}
            err = validation_to_input_error(exc, file, None, raw.get("params") or {})
            field = ".".join(loc + ["params"] + ([err.field] if err.field else []))
            expected = ", ".join(spec.params.model_fields)
            raise InputError(f"{err.message} (term '{name}' takes: {expected})", file=file,
                             field=field, line=node_line(root, loc + ["params"] +
                                                          (err.field.split(".") if err.field else [])))
        validated[name] = params
        if entry.weight != 0:
            terms.append((spec, float(entry.weight), params))
    if model.collision_term not in model.terms:
        raise InputError(f"collision_term '{model.collision_term}' is not among the terms",
                         file=file, field="collision_term", line=node_line(root, ["collision_term"]))
    _check_weights(model, validated, file, root)
    return RewardConfig(terms=terms, collision_term=model.collision_term, source=file)


def _check_weights(model: RewardsFile, params: dict[str, TermParams], file: Path | None, root
                   ) -> None:
    """Refuse a composite that rewards crashing or is zero everywhere; warn on a free collision."""
    if all(entry.weight == 0 for entry in model.terms.values()):
        raise InputError("every weight is 0: the reward would be 0 whatever the vehicle does",
                         file=file, field="terms", line=node_line(root, ["terms"]))
    name = model.collision_term
    w = model.terms[name].weight
    lo, hi = TERMS[name].range_of(params[name])
    loc = ["terms", name, "weight"]
    best = 0.0 if w == 0 else w * hi if w > 0 else w * lo  # the most a collision can be worth
    if best > 0:
        raise InputError(f"a weight of {w:g} makes a collision worth up to {best:+g} (the term "
                         f"'{name}' ranges over [{lo:g}, {hi:g}]): crashing would be rewarded; "
                         f"give a weight >= 0", file=file, field=".".join(loc),
                         line=node_line(root, loc))
    if w == 0:
        warn_input(f"0: a collision costs nothing beyond ending the episode", file=file,
                   field=".".join(loc), line=node_line(root, loc))


def load_rewards(path: str | Path | None = None) -> RewardConfig:
    """Read and validate a rewards file (default: the shipped rewards.yaml)."""
    path = Path(path) if path is not None else DEFAULT_REWARDS
    if not path.exists() and not path.is_absolute() and (DEFAULT_REWARDS.parent / path).exists():
        path = DEFAULT_REWARDS.parent / path  # a shipped rewards file named from anywhere
    data, root = read_yaml(path)
    if not isinstance(data, dict):
        raise InputError("expected a mapping with 'terms'", file=path, line=1)
    return parse_rewards(data, path.resolve(), root)


class CompositeReward:
    """The weighted sum of the terms while the gap to the LV is > 0, else the collision term alone.

    Called on a batch `Transition`, returns `r_<term>` (the weighted contribution w_i f_i, zero for
    the other terms at a collision and for cases no longer running) and `reward` (their sum), each
    (N,). A term may return a scalar, its value for every case (0.0 where it applies to none).
    """

    def __init__(self, config: RewardConfig):
        self.config = config

    @property
    def names(self) -> list[str]:
        return [spec.name for spec, _, _ in self.config.terms]

    def __call__(self, tr: Transition) -> dict[str, np.ndarray]:
        n = tr.active.size
        running = tr.active & (tr.state.gap > 0.0)
        # Cases whose contribution is forced to 0: finished ones, and at a collision all terms but
        # the collision term. Index lists, as most steps zero few or none.
        idle_running = None if running.all() else np.flatnonzero(~running)
        idle_active = None if tr.active.all() else np.flatnonzero(~tr.active)
        out: dict[str, np.ndarray] = {}
        total = np.zeros(n)
        for spec, weight, params in self.config.terms:
            value = spec.fn(tr, params)
            if np.ndim(value) == 0:
                if value == 0:  # the common "applies nowhere": nothing to weight or add
                    out["r_" + spec.name] = np.zeros(n)
                    continue
                value = np.full(n, float(value) * weight)
            else:
                value = value * weight  # a new array, so zeroing in place is safe
            idle = idle_active if spec.name == self.config.collision_term else idle_running
            if idle is not None:
                value[idle] = 0.0
            out["r_" + spec.name] = value
            total += value
        out["reward"] = total
        return out


def resolve_rewards(cli_path: str | Path | None, scenario=None) -> RewardConfig:
    """`--rewards` beats the scenario's own `rewards:` file, which beats the shipped default."""
    if cli_path is not None:
        return load_rewards(cli_path)
    if scenario is not None and scenario.rewards:
        path = scenario.base_dir / scenario.rewards
        if not path.is_file():
            raise InputError(f"rewards file {path} not found", file=scenario.source,
                             field="rewards", line=scenario.line_of("rewards"))
        return load_rewards(path)
    return load_rewards(None)


def probe_transition(dt: float = 0.04, **values: Any) -> Transition:
    """A synthetic batch Transition for inspecting terms (plots, tests).

    Keyword arguments set Snapshot or Transition fields (scalars or arrays, broadcast together);
    the rest describe a follower at 10 m/s, 30 m behind a leader at 10 m/s, no signal, a = 0.
    """
    from dataclasses import fields

    from sicontrol.signal import NONE
    from sicontrol.simulator import Snapshot

    shape = np.broadcast(*[np.asarray(v) for v in values.values()]).shape if values else ()
    shape = shape or (1,)
    n = int(np.prod(shape))

    def arr(name: str, default: Any) -> np.ndarray:
        return np.broadcast_to(np.asarray(values.get(name, default)), shape).reshape(n).copy()

    snap_defaults = dict(fv_x=-100.0, fv_v=10.0, fv_a=0.0, lv_x=-70.0, lv_v=10.0, lv_a=0.0, gap=30.0,
                         dv=0.0, ttc=np.inf, phase=NONE, time_left=np.inf, time_to_red=np.inf,
                         d_tl=np.nan, ssd=np.nan, margin=np.nan, virtual=False, eff_gap=None,
                         eff_v=None, eff_a=0.0, lv_beyond=False)
    snap = {name: arr(name, default) for name, default in snap_defaults.items() if default is not None}
    snap["eff_gap"] = arr("eff_gap", snap["gap"])
    snap["eff_v"] = arr("eff_v", snap["lv_v"])
    state = Snapshot(t=0.0, **snap)
    tr_defaults = dict(active=True, a_cmd=snap["fv_a"], a_cmd_prev=snap["fv_a"], shield=False,
                       jerk=0.0, collision=False, crossed=False, t_cross=np.nan,
                       red_violation=False, done=False)
    known = {f.name for f in fields(Transition)} | {f.name for f in fields(Snapshot)}
    unknown = set(values) - known
    if unknown:
        raise TypeError(f"unknown fields {sorted(unknown)}")
    return Transition(dt=dt, state=state, **{k: arr(k, v) for k, v in tr_defaults.items()})
