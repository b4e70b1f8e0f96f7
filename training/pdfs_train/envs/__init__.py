"""Environments: obs_v1 features, the task and reward, the surrogate and plant vector envs."""
