"""Trained networks for inference and their files: BC, PPO and the held-out population (no training code)."""
