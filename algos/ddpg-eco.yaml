# DDPG eco-driving: algos/ddpg-pure.yaml with rewards_eco.yaml (issue 13), nothing else changed.
# DDPG. Hyperparameters of the paper's Table 2 unless marked; docs/training.md says why each
# deviation was made and what it buys.
algo: ddpg
description: >
  Paper DDPG (actor lr 1e-3, critic lr 1.5e-3, gamma 0.99, batch 256, buffer 150 000, 3 hidden layers
  of 30, Gaussian exploration of variance 3 (m/s^2)^2 decaying by 0.0005 per decision) with
  tau 0.005 (paper 0.001) and decisions every 0.4 s (paper 0.04 s), on the eco rewards
  (the learning rewards plus the energy term), acting on the change of acceleration.
scenario: training
rewards: rewards_eco.yaml
decision_interval: 0.4
total_timesteps: 20000
seed: 0
checkpoint_every: 10000
selection: {every: 1250}  # as algos/ddpg-pure.yaml
reward_scale: 0.1
# Act on the change of acceleration, at most 1 m/s^2 per decision (docs/training.md): with
# acceleration actions the policies kept a +-2 m/s^2 limit cycle (mean |jerk| 1.3-4.7 m/s^3).
max_change: 1.0
# line_log_distance: the distance to the line on a log scale; without it the policies stood a
# median 15-25 m short of the line at red (docs/model.md "Observation").
observation: {sensor_range: 200, spat: true, previous_acceleration: true, line_log_distance: true}
hyperparameters:
  actor_learning_rate: 1.0e-3
  critic_learning_rate: 1.5e-3
  gamma: 0.99
  batch_size: 256
  tau: 0.005
  buffer_size: 150000
  net_arch: [30, 30, 30]
  learning_starts: 2000
noise:
  initial_variance: 3.0
  decay: 0.0005
  min_variance: 0.01
sb3: {}
