# The default DDPG (`sictl train --algo ddpg`): a correction to the tuned IDM, competent on
# 10 of 10 seeds (docs/results.md). algos/ddpg-pure.yaml is the same algorithm with no base law.
# DDPG. Hyperparameters of the paper's Table 2 unless marked; docs/training.md says why each
# deviation was made and what it buys.
algo: ddpg
description: >
  Paper DDPG (actor lr 1e-3, critic lr 1.5e-3, gamma 0.99, batch 256, buffer 150 000, 3 hidden layers
  of 30, Gaussian exploration of variance 3 (m/s^2)^2 decaying by 0.0005 per decision) with
  tau 0.005 (paper 0.001) and decisions every 0.4 s (paper 0.04 s), on the learning rewards,
  acting on a correction of at most 0.5 m/s^2 to the tuned IDM's acceleration, set directly each
  decision (residual, idm:T=2,a_max=1.5,b=3; docs/training.md "Direct residuals"), with a pre-tanh
  penalty of 0.1 on the actor (docs/training.md "Saturated actors").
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
# The actor's output before its tanh squash costs 0.1 x its square: without it 8 of grid 32's 10
# actors sat at the bound of the residual (|u| > 0.95 on more than half of hard_brake's
# decisions), where tanh' ~ 0 scales the critic's gradient down, and 3 runs failed a bar; with it
# (grid 35) none does and 10 of 10 are competent (docs/training.md "Saturated actors").
pre_tanh_penalty: 0.1
sb3: {}
