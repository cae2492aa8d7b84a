"""synth: policy graphs for modular reinforcement learning."""

__version__ = "0.1.0"
