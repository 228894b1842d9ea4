"""A trained policy for evaluation: only the actor, read from the run's model.zip.

Loading reads the policy's weights (`policy.pth` inside stable-baselines3's zip) and builds the
deterministic actor as numpy layers: no algorithm object, replay buffer, critic or optimiser. For the
MLP actors sicontrol trains (ReLU hidden layers, tanh output) this is the same function as SB3's
`policy.predict(obs, deterministic=True)`; any other architecture falls back to SB3's own policy.
The actor runs once per decision for the whole (N, D) observation batch (`sicontrol.rollout`).

Model files are pickles/torch archives: load only runs you trust.
"""

from __future__ import annotations

import io
import json
import re
import zipfile
from pathlib import Path

import numpy as np

from sicontrol.inputs import InputError
from sicontrol.training.config import AlgoConfig


def model_file(run_dir: Path) -> Path:
    for candidate in (run_dir / "model.zip", run_dir / "checkpoints" / "model.zip"):
        if candidate.exists():
            return candidate
    raise InputError("no model.zip (nor a checkpoint) in the run directory", file=run_dir)


class MLPActor:
    """y = tanh(W_L relu(... relu(W_1 x + b_1) ...) + b_L), batched.

    Computed in float64, each output summed over its inputs in a fixed left-to-right order: a case's
    action does not depend on how many other cases share the batch (a BLAS product's rounding, and
    numpy's reduction order, do), so batched evaluation and the single env agree to the bit.
    Returned as float32, like SB3's actor.
    """

    def __init__(self, layers: list[tuple[np.ndarray, np.ndarray]]):
        self.layers = [(np.ascontiguousarray(w.T, dtype=np.float64), b.astype(np.float64))
                       for w, b in layers]

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        h = np.asarray(obs, dtype=np.float32).astype(np.float64)
        last = len(self.layers) - 1
        for i, (wt, b) in enumerate(self.layers):
            out = np.repeat(b[None, :], len(h), axis=0)
            for k in range(wt.shape[0]):
                out += h[:, k : k + 1] * wt[k]
            h = np.maximum(out, 0.0) if i < last else out
        return np.tanh(h).astype(np.float32)


def _layers(state: dict[str, np.ndarray], prefix: str) -> list[tuple[np.ndarray, np.ndarray]]:
    """The Linear layers `prefix.<i>.weight/bias` of a torch Sequential, in order."""
    found = sorted({int(m.group(1)) for k in state
                    if (m := re.fullmatch(re.escape(prefix) + r"\.(\d+)\.weight", k))})
    return [(state[f"{prefix}.{i}.weight"], state[f"{prefix}.{i}.bias"]) for i in found]


def load_actor(path: Path, algo: str):
    """The deterministic actor of a saved DDPG/TD3/SAC model as a callable obs (N, D) -> (N, 1)."""
    try:
        with zipfile.ZipFile(path) as zf:
            data = json.loads(zf.read("data"))
            raw = zf.read("policy.pth")
    except (OSError, KeyError, ValueError, zipfile.BadZipFile) as exc:
        raise InputError(f"not a readable stable-baselines3 model ({exc})", file=path) from None
    import torch

    try:
        tensors = torch.load(io.BytesIO(raw), map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 - a torn or foreign file is bad input
        raise InputError(f"cannot read the policy weights ({exc})", file=path) from None
    state = {k: v.detach().numpy().astype(np.float32) for k, v in tensors.items()}
    kwargs = data.get("policy_kwargs", {})
    # Keys that shape only the critic, or the layer sizes (read from the weights themselves).
    plain = {"net_arch", "n_critics", "share_features_extractor", ":type:", ":serialized:"}
    custom = any(k not in plain for k in kwargs)
    if algo == "sac":
        layers = _layers(state, "actor.latent_pi")
        head = ("actor.mu.weight", "actor.mu.bias")
        if not custom and layers and all(k in state for k in head) and not data.get("use_sde"):
            return MLPActor(layers + [(state[head[0]], state[head[1]])])
    else:
        layers = _layers(state, "actor.mu")
        if not custom and layers:
            return MLPActor(layers)
    return _sb3_actor(path, algo)


def _sb3_actor(path: Path, algo: str):
    """Fallback for architectures the numpy actor does not reproduce: SB3's own policy."""
    import torch

    from sicontrol.training.algorithms import algorithm_class

    policy = algorithm_class(algo).load(path, device="cpu").policy

    def act(obs: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            out, _ = policy.predict(obs, deterministic=True)
        return np.asarray(out, dtype=np.float32)
    return act


class TrainedPolicy:
    """A training run's deterministic actor with the decision settings it was trained with."""

    def __init__(self, run_dir: Path, config: AlgoConfig, model_path: Path | None = None):
        self.run_dir = run_dir
        self.config = config
        self.actor = load_actor(model_path or model_file(run_dir), config.algo)
        self.name = f"{config.algo}:{run_dir.name}"
        self.observation = config.observation
        self.decision_interval = config.decision_interval
        self.max_change = config.max_change
        self.action_span = config.action_span
        self.residual = config.residual

    def actions(self, obs: np.ndarray) -> np.ndarray:
        """Normalised actions (N,) for an (N, D) batch."""
        return np.asarray(self.actor(obs), dtype=float).reshape(len(obs))
