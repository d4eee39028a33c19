"""PPO training of one creature on a batched task."""
