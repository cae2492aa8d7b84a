"""Units with a learned return head under the executor: a hand-made case worked out by hand."""

import numpy as np
import pytest
import torch

from synth.errors import GraphError
from synth.graph import Executor, RouterUnit, forced_return_pct
from synth.graph.returning import ReturnHeadUnit, returning_graph


def _graph(return_logit, k_min: int, k_max: int, greedy: bool = True, seed: int = 0):
    """Router always calls s0 then s1 alternately; each unit's return logit is ``return_logit(obs, step)``."""
    calls = {"n": 0}

    def scorer(obs, ctx):
        calls["n"] += 1
        return np.array([1.0, 0.0]) if calls["n"] % 2 else np.array([0.0, 1.0])

    asked = []

    def heads_of(action):
        def heads(obs):
            asked.append(int(obs[0]))
            return np.eye(3)[action] * 5, return_logit(obs)
        return heads

    rng = np.random.default_rng(seed)
    units = {"s0": ReturnHeadUnit(heads_of(1), greedy=greedy, rng=rng),
             "s1": ReturnHeadUnit(heads_of(2), greedy=greedy, rng=rng)}
    return returning_graph(RouterUnit(["s0", "s1"], scorer), units, k_min, k_max), units


def _calls(ep):
    return [(r.unit, r.duration, r.ended) for r in ep.trace if r.caller is not None]


def test_a_head_that_always_returns_returns_at_k_min_not_before(counting_env):
    graph, units = _graph(lambda obs: 8.0, k_min=3, k_max=7)
    ep = Executor(graph).run_episode(counting_env(length=10))
    # every call is chosen after exactly k_min steps; the last one is cut by the episode's end
    assert _calls(ep) == [("s0", 3, "returned"), ("s1", 3, "returned"), ("s0", 3, "returned"),
                          ("s1", 1, "episode_end")]
    assert all(r.refused_returns == 0 for r in ep.trace)  # the head is never asked before k_min
    assert forced_return_pct(ep.trace) == 0.0
    assert units["s0"].returned + units["s1"].returned == 3
    assert ep.acting == ["s0"] * 3 + ["s1"] * 3 + ["s0"] * 3 + ["s1"]


def test_a_head_that_never_returns_is_forced_at_k_max(counting_env):
    graph, units = _graph(lambda obs: -8.0, k_min=2, k_max=4)
    ep = Executor(graph).run_episode(counting_env(length=10))
    assert _calls(ep) == [("s0", 4, "forced"), ("s1", 4, "forced"), ("s0", 2, "episode_end")]
    assert forced_return_pct(ep.trace) == 100.0
    # consulted at steps 2 and 3 of each full call (k_min <= step < k_max); the last call ends at its step 2
    assert units["s0"].asked + units["s1"].asked == 4
    assert units["s0"].returned == units["s1"].returned == 0


def test_a_return_decided_by_the_state_ends_the_call_there(counting_env):
    # the head returns once the env's step counter reaches 5: a call of s0 from step 0 (k_min=2, k_max=8)
    graph, _ = _graph(lambda obs: 8.0 if obs[0] >= 5 else -8.0, k_min=2, k_max=8)
    ep = Executor(graph).run_episode(counting_env(length=12))
    # s0 returns at step 5; s1 starts at 5, may return from its step 2 (env step 7): returns at once
    assert _calls(ep)[:2] == [("s0", 5, "returned"), ("s1", 2, "returned")]


def test_sampled_returns_fall_between_the_bounds_and_mix_chosen_and_forced(counting_env):
    graph, _ = _graph(lambda obs: -1.5, k_min=2, k_max=6, greedy=False, seed=1)
    ex = Executor(graph)
    calls = [c for s in range(20) for c in _calls(ex.run_episode(counting_env(length=40), seed=s))]
    ended = [c for c in calls if c[2] != "episode_end"]
    assert all(2 <= d <= 6 for _, d, _ in ended)
    assert all(d == 6 for _, d, e in ended if e == "forced")
    kinds = {e for _, _, e in ended}
    assert kinds == {"returned", "forced"}  # p = sigmoid(-1.5) = 0.18 per step over 4 steps: both happen
    # P(no return over the 4 decisions) = 0.82**4 = 0.45: the forced share is near it
    share = sum(e == "forced" for _, _, e in ended) / len(ended)
    assert 0.3 < share < 0.6


def test_bounds_are_checked():
    with pytest.raises(GraphError, match="1 <= k_min <= k_max, got k_min=5, k_max=3"):
        _graph(lambda obs: 0.0, k_min=5, k_max=3)
    with pytest.raises(GraphError, match="k_min=0"):
        _graph(lambda obs: 0.0, k_min=0, k_max=3)


def test_hard_graph_runs_the_trainers_heads_in_one_forward(counting_env):
    """The routing graph of a student with return heads: one encoder forward per deciding step."""
    from synth.nets.policy import PolicyNet, RouterNet
    from synth.ppo.pools import ForwardCounter, encoders
    from synth.ppo.pools import hard_graph

    torch.manual_seed(0)
    units = [PolicyNet("mlp", (1,), 3) for _ in range(2)]
    router = RouterNet("mlp", (1,), 2)
    heads = [torch.nn.Linear(u.encoder.out_dim, 1) for u in units]
    for h in heads:  # always return: every call lasts k_min steps
        torch.nn.init.zeros_(h.weight)
        torch.nn.init.constant_(h.bias, 10.0)
    graph = hard_graph(router, units, horizon=6, greedy=True, seed=0, return_heads=heads, k_min=2)
    with ForwardCounter({"expert": encoders(units), "router": encoders([router])}) as fc:
        ep = Executor(graph, record_buffers=False).run_episode(counting_env(length=10))
    assert [d for _, d, e in _calls(ep)] == [2, 2, 2, 2, 2]
    # 10 acting forwards + one extra at each chosen return (the returning unit's forward is spent on
    # the decision, the next unit forwards the same state again); one router row per call
    assert fc.rows == {"expert": 10 + 4, "router": 5}
