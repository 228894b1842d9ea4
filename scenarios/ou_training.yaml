name: ou_training
description: >
  200 Ornstein-Uhlenbeck leaders through the signal for training (paper section 5): the FV enters
  350 m upstream at a cycle time drawn over the whole cycle, at 0-14 m/s, with its leader 8-250 m
  ahead (beyond the 200 m sensor range the FV drives on free road, as in the signal matrix). The LV
  ignores the signal. A case ends 50 m past the stop line or after 120 s.
dt: 0.04
duration: 120
signal:
  offset: 0
  influence_distance: 200
leader:
  kind: ou
  initial_position: -300
  initial_speed: 7.5
follower:
  speed: 10
  position: -350
end_position: 50
seed: 11
repeat: 200
grid:
  signal.offset: {uniform: [0, 45]}
  follower.speed: {uniform: [0, 14]}
  follower.acceleration: {uniform: [0, 1]}
  leader.initial_position: {uniform: [-342, -100]}
  leader.initial_speed: {uniform: [0, 15]}
