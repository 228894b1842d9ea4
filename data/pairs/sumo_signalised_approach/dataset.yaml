name: sumo_signalised_approach
created: '2026-12-13T12:41:01'
sources:
- ../shared/data/sumo_signalised_approach/pneuma_format_noisy.csv.gz
corridor:
  name: sumo_signalised_approach
  description: 'The SIMULATED development set in ../shared/data/sumo_signalised_approach
    (Eclipse SUMO 1.28, Krauss and IDM drivers, no real pNEUMA record): one straight
    single-lane approach mapped onto Panepistimiou street, Athens, stop line at 37.9795
    N 23.7330 E, bearing 325 deg. The polyline is the road''s two ends as its README
    gives them (x = -400 m and x = +200 m). The influence distance is 350 m: the recording
    covers 395 m upstream, and with 200 m a pair flowing through on green would spend
    under 20 s in the zone and be lost.

    '
  polyline:
  - - 37.976548
    - 23.7356114
  - - 37.980976
    - 23.7316943
  stop_line:
  - 37.9795
  - 23.733
  linear: null
  lanes:
  - name: '1'
    left: 1.75
    right: -1.75
  vehicle_types:
  - Car
  - Taxi
  signal:
    phases:
    - name: green
      duration: 16.0
    - name: amber
      duration: 3.0
    - name: red
      duration: 26.0
    offset: 33.0
    influence_distance: 350.0
    go_accel: 0.0
  exit_distance: 50.0
  min_pair_duration: 20.0
  sample_interval: 0.04
  smoother:
    method: savgol
    window: 2.0
    polyorder: 3
  split_seed: 0
  train_fraction: 0.6
slim: true
counts:
  tracks_on_corridor: 320
  pairs: 160
  train: 96
  test: 64
corridor_file: data/corridors/sumo_signalised_approach.yaml
bad_rows_skipped: 0
bad_rows: []
provenance:
  created: '2026-12-13T12:41:01'
  command:
  - .venv/bin/sictl
  - data
  - import-pneuma
  - ../shared/data/sumo_signalised_approach/pneuma_format_noisy.csv.gz
  - --corridor
  - data/corridors/sumo_signalised_approach.yaml
  - --out
  - data/pairs/sumo_signalised_approach
  - --slim
  git_commit: 77c9eb8102aa201ae8ff7c8b4a5dc3b6eee55fc2+dirty
  versions:
    python: 3.11.7
    platform: Linux-6.18.44-fc-v1607-x86_64-with-glibc2.36
    sicontrol: 0.1.0
    numpy: 2.4.6
    pandas: 3.1.2
    pyarrow: 26.0.1
    pydantic: 2.14.4
    gymnasium: 1.4.0
    stable-baselines3: 2.9.2
    torch: 2.13.0+cpu
    matplotlib: 3.11.2
    typer: 0.29.3
    rich: 15.0.0
    pyyaml: 6.0.4
