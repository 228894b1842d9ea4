name: training
description: >
  The paper's training mix (section 6.1): each episode draws one case at random from the recorded
  pairs' train split (80 of its 96 pairs of the shipped, SIMULATED dataset; the other 16 are held
  back for model selection) and 200 OU leaders through the signal.
include:
  - pairs_train.yaml
  - ou_training.yaml
