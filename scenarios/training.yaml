name: training
description: >
  The paper's training mix (section 6.1): each episode draws one case at random from the recorded
  pairs' train split (96 pairs of the shipped, SIMULATED dataset) and 200 OU leaders through the
  signal.
include:
  - pairs_train.yaml
  - ou_training.yaml
