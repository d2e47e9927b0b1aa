"""pogo: reinforcement learning of a pogo-stick robot's spring and damper, as an experiment tool."""

__version__ = "0.9.0"
