# TD3: as DDPG where it applies (the paper trains no TD3), with SB3's twin critics, delayed policy
# updates and target policy smoothing at their defaults.
algo: td3
description: >
  TD3 with the DDPG settings of algos/ddpg-pure.yaml (paper Table 2 where it applies): actor lr 1e-3,
  critic lr 1.5e-3, gamma 0.99, batch 256, buffer 150 000, 3 hidden layers of 30, decaying Gaussian
  exploration; tau 0.005, decisions every 0.4 s, learning rewards, acting on a bounded
  correction to IDM's acceleration (residual).
scenario: training
rewards: rewards_learning.yaml
decision_interval: 0.4
total_timesteps: 10000
seed: 0
checkpoint_every: 10000
# Validate every 1,250 decisions (default 2,500): validation failures swing by 1-6 checks between
# evaluations 2,500 decisions apart (docs/training.md "Model selection"); the finer grid contains
# the coarser one, so the kept policy scores at least as well on validation.
selection: {every: 1250}
reward_scale: 0.1
# Residual on IDM (docs/training.md, "Residual on IDM"; docs/model.md "Residual action"): the
# action changes a correction of at most 1 m/s^2 to IDM's acceleration (IDM re-evaluated every
# physics step) by at most 0.25 m/s^2 per decision. Otherwise algos/td3-pure.yaml, with the limits span (a
# residual needs it).
max_change: 0.25
residual: {base: idm, span: 1.0}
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
sb3: {policy_delay: 2, target_policy_noise: 0.2, target_noise_clip: 0.5}
