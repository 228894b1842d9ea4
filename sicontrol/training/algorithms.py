"""stable-baselines3 algorithms with the paper's separate actor and critic learning rates, optional
regularisers of the actor (CAPS action smoothness, a pre-tanh penalty), and the decaying Gaussian
exploration of the paper's DDPG."""

from __future__ import annotations

import numpy as np
import torch as th
from stable_baselines3 import DDPG, SAC, TD3
from stable_baselines3.common.noise import VectorizedActionNoise
from stable_baselines3.common.utils import update_learning_rate


class _CriticRate:
    """Keeps the critic's optimiser at `critic_learning_rate` (SB3 has one rate for all), scaled
    as the actor's rate is by its schedule (lr_schedule(p) / lr_schedule(1))."""

    critic_learning_rate: float | None = None

    def _update_learning_rate(self, optimizers) -> None:
        if not isinstance(optimizers, list):
            optimizers = [optimizers]
        lr = self.lr_schedule(self._current_progress_remaining)
        self.logger.record("train/learning_rate", lr)
        for opt in optimizers:
            is_critic = opt is self.critic.optimizer
            if is_critic and self.critic_learning_rate is not None:
                update_learning_rate(opt, self.critic_learning_rate * lr / self.lr_schedule(1.0))
            elif opt is getattr(self, "ent_coef_optimizer", None) and \
                    getattr(self, "entropy_learning_rate", None) is not None:
                update_learning_rate(opt, self.entropy_learning_rate)
            else:
                update_learning_rate(opt, lr)


class _ActorRegularisers:
    """Terms added to the actor's loss, each over a replay batch:

    - CAPS (Mysore et al. 2021, "Regularizing action policies for smooth control"):

          temporal * mean ||mu(s) - mu(s')||  +  spatial * mean ||mu(s) - mu(s + e)||,  e ~ N(0, sd^2),

      over transitions s -> s', with mu the deterministic action (SAC: the mean squashed by tanh),
      in normalised action units. With actions that are the change of acceleration, the temporal
      term is a cost on its second difference: the alternating changes that the jerk reward does
      not remove (docs/training.md, *rougher than bare IDM*).
    - the pre-tanh penalty `pre_tanh * mean x(s)^2`, x the actor's output before the tanh squash
      (SAC: the mean of its Gaussian, which the original SAC code regularises likewise). Where x
      is large, tanh' ~ 0 scales the critic's gradient down by orders of magnitude, and measured
      DDPG and TD3 actors stayed at the bound (docs/training.md, "Saturated actors"); the
      penalty's gradient, 2 pre_tanh x, grows with x and pulls it back, and near u = 0 it is
      almost nothing.

    stable-baselines3's train() computes the actor loss inline, so the terms' gradient is added by a
    pre-step hook of the actor's optimiser (torch's `register_step_pre_hook`): the step then follows
    the gradient of the sum, as if the loss had the terms, on a batch of its own. `smoothness` is a
    (temporal, spatial, sd) tuple and `pre_tanh_penalty` a weight, both saved with the model; None or
    zero weights: no hook."""

    smoothness: tuple[float, float, float] | None = None
    pre_tanh_penalty: float = 0.0

    def _setup_model(self) -> None:
        super()._setup_model()
        caps = self.smoothness is not None and (self.smoothness[0] > 0 or self.smoothness[1] > 0)
        if caps or self.pre_tanh_penalty > 0:
            self.actor.optimizer.register_step_pre_hook(self._add_regulariser_gradient)

    def _mean_action(self, obs: th.Tensor) -> th.Tensor:
        return self.actor(obs)

    def _pre_tanh(self, obs: th.Tensor) -> th.Tensor:
        # TD3's (and DDPG's) actor: mu = Sequential(..., Linear, Tanh)
        assert isinstance(self.actor.mu[-1], th.nn.Tanh), "stable-baselines3's TD3 actor changed"
        features = self.actor.extract_features(obs, self.actor.features_extractor)
        return self.actor.mu[:-1](features)

    def _add_regulariser_gradient(self, optimizer, args, kwargs) -> None:
        temporal, spatial, sd = self.smoothness or (0.0, 0.0, 0.0)
        data = self.replay_buffer.sample(self.batch_size, env=self._vec_normalize_env)
        loss = th.zeros(())
        if temporal > 0 or spatial > 0:
            action = self._mean_action(data.observations)
        if temporal > 0:
            step = th.linalg.vector_norm(action - self._mean_action(data.next_observations), dim=1)
            loss = loss + temporal * step.mean()
            self.logger.record_mean("train/temporal_smoothness", step.mean().item())
        if spatial > 0:
            near = data.observations + sd * th.randn_like(data.observations)
            loss = loss + spatial * th.linalg.vector_norm(action - self._mean_action(near), dim=1).mean()
        if self.pre_tanh_penalty > 0:
            x2 = self._pre_tanh(data.observations).square().mean()
            loss = loss + self.pre_tanh_penalty * x2
            self.logger.record_mean("train/pre_tanh_square", x2.item())
        loss.backward()


class _Options(_ActorRegularisers, _CriticRate):
    """The keyword options of ours, set before stable-baselines3's constructor builds the model
    (`_setup_model` reads `smoothness` and `pre_tanh_penalty`)."""

    def __init__(self, *args, critic_learning_rate: float | None = None,
                 smoothness: tuple[float, float, float] | None = None,
                 pre_tanh_penalty: float = 0.0, **kwargs):
        self.critic_learning_rate = critic_learning_rate
        self.smoothness = smoothness
        self.pre_tanh_penalty = pre_tanh_penalty
        super().__init__(*args, **kwargs)


class DDPGSeparateRates(_Options, DDPG):
    pass


class TD3SeparateRates(_Options, TD3):
    pass


class SACSeparateRates(_Options, SAC):
    def __init__(self, *args, entropy_learning_rate: float | None = None, **kwargs):
        self.entropy_learning_rate = entropy_learning_rate
        super().__init__(*args, **kwargs)

    def _mean_action(self, obs: th.Tensor) -> th.Tensor:
        return self.actor(obs, deterministic=True)

    def _pre_tanh(self, obs: th.Tensor) -> th.Tensor:
        mean, _, _ = self.actor.get_action_dist_params(obs)
        return mean


_CLASSES = {"ddpg": DDPGSeparateRates, "td3": TD3SeparateRates, "sac": SACSeparateRates}


def algorithm_class(name: str):
    return _CLASSES[name]


class DecayingGaussianNoise(VectorizedActionNoise):
    """N(0, var_k) exploration with var_k = max(var_0 (1 - decay)^k, var_min), k counting decisions
    over all envs (a call draws one per env and counts n_envs).

    Variances are in (m/s^2)^2; the noise is divided by `accel_per_unit` (m/s^2 per unit of the
    normalised action, (a_max - a_min)/2 = 3 for the paper's limits). Episode resets do not restart
    the decay, and the counter is saved with the model, so a resumed run continues it. It is already
    vectorised (one draw per env), so stable-baselines3 does not wrap it again.
    """

    def __init__(self, initial_variance: float, decay: float, min_variance: float,
                 accel_per_unit: float, n_envs: int = 1, seed: int = 0):
        # VectorizedActionNoise's own __init__ copies a base noise per env; this one draws for all.
        self.initial_variance, self.decay, self.min_variance = initial_variance, decay, min_variance
        self.accel_per_unit, self.n_envs = accel_per_unit, n_envs
        self.k = 0
        self.rng = np.random.default_rng(seed)

    @property
    def variance(self) -> float:
        return max(self.initial_variance * (1.0 - self.decay) ** self.k, self.min_variance)

    def __call__(self) -> np.ndarray:
        sd = np.sqrt(self.variance) / self.accel_per_unit
        self.k += self.n_envs
        return self.rng.normal(0.0, sd, size=(self.n_envs, 1)).astype(np.float32)

    def reset(self, indices=None) -> None:
        pass

    def __repr__(self) -> str:
        return f"DecayingGaussianNoise(var0={self.initial_variance}, decay={self.decay}, k={self.k})"
