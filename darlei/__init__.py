"""darlei: evolve embodied agents with deep reinforcement learning in parallel simulations."""

__version__ = "0.1.0"
