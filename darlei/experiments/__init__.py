"""Experiments on a finished run: retraining agents with new seeds (noise) and training them on
other tasks (evaluate), through the execution machinery (docs/architecture.md)."""
