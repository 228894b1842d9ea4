# The paper's composite plus documented terms that make it learnable in minutes
# (docs/model.md, docs/results.md). The paper-exact composite stays in rewards.yaml.
description: >
  Paper terms and weights, plus: desired_speed (drive on at v_des = 15 m/s on a free road; the paper's
  terms give almost nothing for driving on), red_violation (running the red costs like a collision
  with the virtual stop-line vehicle), stop_short (standing at red more than 2 m before the line
  with nothing ahead costs linearly), shield (each step the shield has to override the policy costs)
  and shield_margin (approaching the shield's zone costs gradually); the speed-limit weight is 20
  (paper 2: agents raced a green at 21 m/s and then ran the red) and the speed term is linear
  above the limit (paper: squared; with it every DDPG run of grid 16 drove more than 10 % over
  the limit); the jerk term penalises |j|
  linearly (exponent 1, weight 20) instead of the paper's fourth root, which costs any change almost
  the same whatever its size and so does not lower the mean |jerk|.
collision_term: collision
terms:
  signal:
    weight: 1.0
    params: {s0: 2.0, T: 1.5, sigma: 1.0, reaction_time: 1.5, a_comf: -2.0,
             influence_distance: 200.0, accel: applied}
  ttc:
    weight: 1.5
    params: {threshold: 4.0, leader: effective}
  efficiency:
    weight: 1.5
    params: {s0: 2.0, T: 1.5, sigma: 1.0, range: 200.0, leader: real}
  acceleration:
    weight: 0.3
    params: {a_min: -4.0, a_max: 2.0, accel: applied}
  jerk:
    weight: 20.0
    params: {a_min: -4.0, a_max: 2.0, accel: applied, exponent: 1.0}
  # Linear over the limit (the paper squares it): with the square, 10 % over costs 0.01 and every
  # DDPG run of grid 16 drove more than 10 % over the limit (docs/training.md, issue 11).
  speed:
    weight: 20.0
    params: {v_limit: 15.0, exponent: 1.0}
  collision:
    weight: 50.0
    params: {}
  desired_speed:
    weight: 1.0
    params: {v_des: 15.0, free_gap: 100.0}
  red_violation:
    weight: 50.0
    params: {}
  # Standing at red short of the line costs linearly (the signal term's log-normal tail is flat
  # there): policies without it stood a median 15-25 m short (docs/training.md, issue 11). Full cost
  # from 5 m beyond s0 (with scale 20, 9 of 10 runs of each algorithm of grid 16 stood more than
  # 5 m short somewhere).
  stop_short:
    weight: 3.0
    params: {s0: 2.0, scale: 5.0, v_stand: 1.0, influence_distance: 200.0}
  shield:
    weight: 5.0
    params: {}
  shield_margin:
    weight: 1.0
    params: {factor: 1.3, reaction_time: 1.5, a_min: -4.0}
