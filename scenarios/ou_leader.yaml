name: ou_leader
description: >
  Car-following behind Ornstein-Uhlenbeck leaders (paper section 5: mu = 7.5 m/s, theta = 0.133 1/s,
  sigma = sqrt(15) m/s^(1/2) per s^(1/2), accelerations clipped to +-2 m/s^2, speed to [0, 15] m/s)
  through the signal. The LV ignores the signal; the FV must stop for it. 8 arrival phases x 5 seeded
  leaders = 40 cases; each case ends 50 m past the stop line or after 150 s.
dt: 0.04
duration: 150
signal:
  offset: 0
  influence_distance: 200
leader:
  kind: ou
  initial_position: -330
  initial_speed: 9
follower:
  speed: 9
  gap: 25
end_position: 50
seed: 7
grid:
  signal.offset: [0, 6, 12, 16, 18, 24, 32, 40]
  leader.initial_speed: [5, 7, 9, 11, 13]
