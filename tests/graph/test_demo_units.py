"""The demo's scripted units under commitment bounds (real MiniGrid DoorKey)."""

from synth.demo.core import build_demo_graph
from synth.envs.minigrid import make_env
from synth.graph import Executor


def test_scripted_unit_waits_out_a_refused_return():
    # DoorKey-8x8 at seed 6 (the demo pipeline at seed 5, its second episode) puts the key one step away: fetch_key holds it after one step and
    # returns before k_min=2; the refused Return must become a no-op, not a second Return
    env = make_env("MiniGrid-DoorKey-8x8-v0")
    graph = build_demo_graph(env, k_min=2, k_max=40)
    episode = Executor(graph, record_buffers=False).run_episode(env, seed=6, max_steps=200)
    env.close()
    assert episode.success
    fetch = [r for r in episode.trace if r.unit == "fetch_key"]
    assert fetch and all(r.duration >= 2 for r in fetch if r.ended == "returned")
    assert sum(r.refused_returns for r in episode.trace) >= 1
