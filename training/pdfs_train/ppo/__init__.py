"""CleanRL-style PPO: agent with a fast update kernel, GAE and normalisers, trainer, Algorithm 2."""
