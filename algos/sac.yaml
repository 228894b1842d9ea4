# The default SAC (`sictl train --algo sac`): a correction to the tuned IDM, competent on
# 9 of 10 seeds (docs/results.md). algos/sac-pure.yaml is the same algorithm with no base law.
# SAC. Hyperparameters of the paper's Table 3 unless marked; docs/training.md says why each
# deviation was made and what it buys.
algo: sac
description: >
  Paper SAC (actor lr 1e-3, critic lr 2e-3, gamma 0.99, automatic temperature with target entropy -2,
  initial temperature read as ln(alpha) = -2, temperature lr 1e-3, buffer 300 000) with 2 hidden layers
  of 64 and batch 256 (paper: 5 of 128, batch 512, about 77 decisions/s here, too slow for 15
  minutes), tau 0.005 (paper 0.001) and decisions every 0.4 s (paper 0.04 s), on the learning
  rewards, acting on a correction of at most 0.5 m/s^2 to the tuned IDM's acceleration, set
  directly each decision (residual, idm:T=2,a_max=1.5,b=3; docs/training.md "Direct residuals").
scenario: training
rewards: rewards_learning.yaml
decision_interval: 0.4
total_timesteps: 10000
seed: 0
checkpoint_every: 10000
# Validation holds the matrix to IDM's pace (a mean delay at most 10 % above bare IDM's; without
# it residual policies passed the bars by driving IDM more slowly, docs/training.md). Validate
# every 1,250 decisions (default 2,500): validation failures swing by 1-6 checks between
# evaluations 2,500 decisions apart (docs/training.md "Model selection"); the finer grid contains
# the coarser one, so the kept policy scores at least as well on validation. trained_only: only
# policies after the first gradient step compete (before it the actor drives as the base law).
selection: {every: 1250, pace: true, trained_only: true}
reward_scale: 0.1
# Direct residual on the tuned IDM (docs/training.md, "Direct residuals"; docs/model.md
# "Residual action"): the action is the correction itself, r = u x span, with span 0.5 m/s^2
# (max_change 1.0 = 2 x span never binds: where it binds the critic is flat in u and grid 28's
# policies reversed r at almost every decision; with span 1 grid 31's DDPG and TD3 policies
# saturated at +-1 and broke the speed limit or crawled), on the IDM that passes every bar
# (competence.TUNED_IDM), re-evaluated every physics step.
max_change: 1.0
residual: {base: "idm:T=2,a_max=1.5,b=3", span: 0.5, action: target}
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
