"""synth: policy graphs for modular reinforcement learning.

The training API is loaded on first use, so ``import synth`` stays light (no torch)::

    import synth
    model = synth.PPO("cnn", "KeyCorridorS3R1", k=3, horizon=5)   # synth.ppo.agent.PPO
    model.learn(4096, callback=synth.CheckpointCallback(2, "ckpts"))
"""

__version__ = "0.1.0"

#: Public names and the modules that define them (imported on first access).
_LAZY = {
    "PPO": "synth.ppo.agent",
    "executable_graph": "synth.ppo.agent",
    "BaseCallback": "synth.ppo.callbacks",
    "CallbackList": "synth.ppo.callbacks",
    "CheckpointCallback": "synth.ppo.callbacks",
    "EvalCallback": "synth.ppo.callbacks",
    "ProgressBarCallback": "synth.ppo.callbacks",
    "ResumeCallback": "synth.ppo.callbacks",
}

__all__ = ["__version__", *_LAZY]


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'synth' has no attribute {name!r}")


def __dir__():
    return sorted(__all__)
