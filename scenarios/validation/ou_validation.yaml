name: ou_validation
description: >
  Model selection: car-following behind Ornstein-Uhlenbeck leaders through the signal, disjoint
  from the test scenario (scenarios/ou_leader.yaml): the same leader process and plan, other
  leaders (seed 9041 instead of 7), 6 other arrival phases (3, 9, 14, 21, 28, 36 s) x 3 other
  leader speeds (6, 10, 14 m/s) = 18 cases. Held to ou_leader's bars.
dt: 0.04
duration: 150
signal:
  offset: 0
  influence_distance: 200
leader:
  kind: ou
  initial_position: -330
  initial_speed: 10
follower:
  speed: 9
  gap: 25
end_position: 50
seed: 9041
grid:
  signal.offset: [3, 9, 14, 21, 28, 36]
  leader.initial_speed: [6, 10, 14]
