name: pairs_train
description: >
  Training leaders from recorded pairs: each episode draws one pair of the train split of the shipped
  (SIMULATED, see data/README.md) dataset, replays its leader and starts the FV as the human did.
dt: 0.04
duration: 120
leader:
  kind: recorded
  dataset: data/pairs/sumo_signalised_approach
  split: train
  length: 4.6
