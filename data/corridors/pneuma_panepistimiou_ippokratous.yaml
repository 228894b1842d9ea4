name: pneuma_panepistimiou_ippokratous
description: >
  EXAMPLE for real pNEUMA data (Barmpounakis and Geroliminis 2020): the paper's site, the three-lane
  Panepistimiou street approach (Syntagma -> Omonia, bearing about 325 deg) to its T-intersection with
  Ippokratous, about 200 m of signal influence, recorded on 1 November 2018 in the morning peak.
  The coordinates below are APPROXIMATE (a straight line at bearing 325 deg through the stop line):
  before importing, check the stop line and the lane bands against the recording (plot a few tracks'
  lat/lon), and follow the street's curve with more polyline points if needed. The importer exits
  with "no sample lies on the corridor" when the geometry misses the tracks. The signal offset (the
  cycle time at the file's time 0) must come from the recording (the paper takes the plan from
  Zhou et al. 2021, who inferred it with DBSCAN); 0 here is a placeholder to replace.
polyline:                       # WGS84 [lat, lon], in the direction of travel
  - [37.976548, 23.7356114]     # 400 m upstream of the stop line
  - [37.978024, 23.7343057]     # 200 m upstream
  - [37.9803856, 23.7322166]    # 120 m past the stop line
stop_line: [37.9795, 23.733]
lanes:                          # metres to the left (+) of the polyline; 3 lanes of 3.2 m
  - {name: left, left: 4.8, right: 1.6}
  - {name: middle, left: 1.6, right: -1.6}
  - {name: right, left: -1.6, right: -4.8}
vehicle_types: [Car, Taxi]      # pNEUMA also has Bus, Medium Vehicle, Heavy Vehicle, Motorcycle
signal:
  phases:
    - {name: green, duration: 16}
    - {name: amber, duration: 3}
    - {name: red, duration: 26}
  offset: 0                     # PLACEHOLDER: the cycle time at the recording's t = 0
  influence_distance: 200
exit_distance: 50
min_pair_duration: 20
sample_interval: 0.04           # pNEUMA: 25 Hz
smoother: {method: savgol, window: 2.0, polyorder: 3}
split_seed: 0
train_fraction: 0.6
