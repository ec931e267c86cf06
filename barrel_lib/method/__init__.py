"""The paper's method: the Atari envs, Nature-CNN and BAM-CNN, the PGD attack, Algorithm 1's recovery, one decision
(``decide``), the metrics, and playing whole games."""
