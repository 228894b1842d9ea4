# rewards_learning.yaml plus the energy term (issue 13): the eco-driving reward. Every other term,
# weight and parameter is the learning reward's (docs/model.md, docs/results.md "Eco-driving").
description: >
  The learning reward (rewards_learning.yaml) plus energy: the VT-CPFM-1 fuel the documented petrol
  car burns beyond 0.0524 mL per metre driven (its consumption cruising at 15 m/s), over 6 mL/s,
  clipped to [-1, 1], weight 2: cruising at 15 m/s costs 0, idling 0.20 per step, accelerating at
  1 m/s^2 at 10 m/s 0.40. A rate alone (no credit per metre) made standing cheaper than driving
  (idling 0.59 against cruising 0.79 mL/s): the agents stopped short of the line and waited.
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
  # there): policies without it stood a median 15-25 m short (docs/training.md, issue 11).
  stop_short:
    weight: 3.0
    params: {s0: 2.0, scale: 5.0, v_stand: 1.0, influence_distance: 200.0}
  shield:
    weight: 5.0
    params: {}
  shield_margin:
    weight: 1.0
    params: {factor: 1.3, reaction_time: 1.5, a_min: -4.0}
  energy:
    weight: 2.0
    params: {vehicle: petrol, reference: 6.0, credit: 0.0524}
