"""PPO over policy graphs, the trainer shared by the browser teacher, fine-tuning and route 2.

:class:`synth.ppo.agent.PPO` is the library's entry point (stable-baselines3's ``learn`` / ``save`` /
``load`` / ``predict``); :class:`synth.ppo.trainer.GraphPPO` collects and updates; :mod:`synth.ppo.core`
holds the maths, :mod:`synth.ppo.pools` the routing methods over a pool, :mod:`synth.ppo.episodes`
counted evaluation episodes, :mod:`synth.ppo.config` the one PPO dataclass.
"""
