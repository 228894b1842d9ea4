name: pairs_test
description: >
  The real-world style evaluation (paper section 6.1): every pair of the test split of the shipped
  dataset, one case each. Each case replays the pair's leader and starts the FV from the recorded
  human follower's initial state, under the dataset's signal plan at the pair's start time. The
  shipped dataset is SIMULATED (SUMO drivers, see data/README.md), not pNEUMA. Positions are vehicle
  centres, as the drone sees them, so the leader's length (4.6 m, the set's mean) is taken off the
  centre-to-centre distance to give a bumper gap.
dt: 0.04
duration: 120
leader:
  kind: recorded
  dataset: data/pairs/sumo_signalised_approach
  split: test
  length: 4.6
