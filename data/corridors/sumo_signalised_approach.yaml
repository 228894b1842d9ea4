name: sumo_signalised_approach
description: >
  The SIMULATED development set in ../shared/data/sumo_signalised_approach (Eclipse SUMO 1.28,
  Krauss and IDM drivers, no real pNEUMA record): one straight single-lane approach mapped onto
  Panepistimiou street, Athens, stop line at 37.9795 N 23.7330 E, bearing 325 deg. The polyline is the
  road's two ends as its README gives them (x = -400 m and x = +200 m). The influence distance is
  350 m: the recording covers 395 m upstream, and with 200 m a pair flowing through on green would
  spend under 20 s in the zone and be lost.
polyline:
  - [37.976548, 23.7356114]
  - [37.980976, 23.7316943]
stop_line: [37.9795, 23.733]
lanes:
  - {name: "1", left: 1.75, right: -1.75}
vehicle_types: [Car, Taxi]
signal:
  phases:
    - {name: green, duration: 16}
    - {name: amber, duration: 3}
    - {name: red, duration: 26}
  # Green onsets at t = 12 + 45 k s on the recording clock, so the cycle time at t = 0 is 33 s.
  offset: 33
  influence_distance: 350
exit_distance: 50
min_pair_duration: 20
sample_interval: 0.04
smoother: {method: savgol, window: 2.0, polyorder: 3}
split_seed: 0
train_fraction: 0.6
