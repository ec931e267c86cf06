"""Training the agents (SB3 PPO, plain and adversarial): the cell's config, PPO pieces, resume and park, locks,
export, checkpoints, the queue, and the RL Zoo's reference runs."""
