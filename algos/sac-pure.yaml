# Pure SAC (no base law): the policy alone sets the change of acceleration. `--algo sac` is
# algos/sac.yaml, which corrects the tuned IDM instead: this file trained no competent policy
# on 10 seeds (grid 27, docs/training.md), and it is kept for that comparison.
# SAC. Hyperparameters of the paper's Table 3 unless marked; docs/training.md says why each
# deviation was made and what it buys.
algo: sac
description: >
  Paper SAC (actor lr 1e-3, critic lr 2e-3, gamma 0.99, automatic temperature with target entropy -2,
  initial temperature read as ln(alpha) = -2, temperature lr 1e-3, buffer 300 000) with 2 hidden layers
  of 64 and batch 256 (paper: 5 of 128, batch 512, about 77 decisions/s here, too slow for 15
  minutes), tau 0.005 (paper 0.001) and decisions every 0.4 s (paper 0.04 s), on the learning rewards, acting on the change of acceleration.
scenario: training
rewards: rewards_learning.yaml
decision_interval: 0.4
total_timesteps: 20000
seed: 0
checkpoint_every: 10000
# Validate every 1,250 decisions (default 2,500): validation failures swing by 1-6 checks between
# evaluations 2,500 decisions apart (docs/training.md "Model selection"); the finer grid contains
# the coarser one, so the kept policy scores at least as well on validation.
selection: {every: 1250}
reward_scale: 0.1
# Act on the change of acceleration, at most 1 m/s^2 per decision (docs/training.md): with
# acceleration actions the policies kept a +-2 m/s^2 limit cycle (mean |jerk| 1.3-4.7 m/s^3).
max_change: 1.0
# line_log_distance: the distance to the line on a log scale; without it the policies stood a
# median 15-25 m short of the line at red (docs/model.md "Observation").
observation: {sensor_range: 200, spat: true, previous_acceleration: true, line_log_distance: true}
hyperparameters:
  actor_learning_rate: 1.0e-3
  critic_learning_rate: 2.0e-3
  gamma: 0.99
  batch_size: 256
  tau: 0.005
  buffer_size: 300000
  net_arch: [64, 64]
  learning_starts: 2000
entropy:
  initial_log_alpha: -2.0
  target_entropy: -2.0
  learning_rate: 1.0e-3
sb3: {}
