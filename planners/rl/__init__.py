"""Reinforcement-learning planners on stable-baselines3 / sb3-contrib, and their SB3 bridge."""
