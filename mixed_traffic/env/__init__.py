"""The envs: PettingZoo parallel (every vehicle an agent) and Gymnasium (the ego alone)."""
