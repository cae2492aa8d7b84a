import numpy as np
import pytest

from synth.errors import GraphError
from synth.graph import (
    RETURN,
    CallableUnit,
    Delegate,
    Executor,
    PolicyGraph,
    Return,
    RouterUnit,
    collapse_score,
    forced_return_pct,
    switch_rate,
    trace_metrics,
    two_level_graph,
    usage_entropy,
    usage_shares,
)


def always(action):
    return lambda obs, ctx: action


def test_graph_validation_errors():
    with pytest.raises(GraphError, match="root `nope` is not a unit"):
        PolicyGraph({"a": always(0)}, [], root="nope")
    with pytest.raises(GraphError, match=r"edge \(a -> b\) names unknown unit `b`"):
        PolicyGraph({"a": always(0)}, [("a", "b")], root="a")
    router = RouterUnit(["x"], lambda o, c: [0.0])
    with pytest.raises(GraphError, match="cannot act and has no outgoing edge"):
        PolicyGraph({"r": router}, [], root="r")
    with pytest.raises(GraphError, match="k_max must be"):
        PolicyGraph({"a": always(0)}, [], root="a", commitment={"a": (5, 3)})


def test_two_level_fixed_horizon_trace(counting_env):
    env = counting_env(length=25)
    calls = iter([0, 1, 0])

    graph = two_level_graph(lambda obs, ctx: np.eye(2)[next(calls)], [always(0), always(1)], horizon=10)
    result = Executor(graph).run_episode(env)
    spec = [(r.unit, r.start_step, r.end_step, r.ended) for r in result.trace]
    assert spec == [("router", 0, 25, "episode_end"), ("s0", 0, 10, "forced"),
                    ("s1", 10, 20, "forced"), ("s0", 20, 25, "episode_end")]
    assert env.actions == [0] * 10 + [1] * 10 + [0] * 5
    assert result.acting == ["s0"] * 10 + ["s1"] * 10 + ["s0"] * 5
    assert result.success and result.length == 25
    assert len(result.buffers["s0"]) == 15 and len(result.buffers["s1"]) == 10


def test_k_min_refuses_early_return_and_k_max_forces(counting_env):
    env = counting_env(length=30)
    seen_refusals = []

    def eager(obs, ctx):  # wants to return at once; acts 2 only when its Return is refused
        seen_refusals.append(ctx.return_refused)
        return 2 if ctx.return_refused else RETURN

    def router(obs, ctx):
        return Delegate("eager") if ctx.last_callee is None else Delegate("slow")

    graph = PolicyGraph({"router": router, "eager": eager, "slow": always(1)},
                        [("router", "eager"), ("router", "slow")], root="router",
                        commitment={"eager": (3, None), "slow": (0, 4)})
    result = Executor(graph).run_episode(env)
    eager_rec = result.trace[1]
    assert (eager_rec.unit, eager_rec.duration, eager_rec.ended, eager_rec.refused_returns) == ("eager", 3, "returned", 3)
    assert env.actions[:3] == [2, 2, 2]
    slow = [r for r in result.trace if r.unit == "slow"]
    assert all(r.duration == 4 for r in slow[:-1]) and all(r.ended == "forced" for r in slow[:-1])
    assert slow[-1].ended == "episode_end"
    assert forced_return_pct(result.trace) == pytest.approx(100 * (len(slow) - 1) / len(slow))


def test_second_early_return_is_an_error(counting_env):
    graph = PolicyGraph({"r": lambda o, c: Delegate("u"), "u": lambda o, c: RETURN}, [("r", "u")],
                        root="r", commitment={"u": (2, None)})
    with pytest.raises(GraphError, match="returned twice before k_min=2"):
        Executor(graph).run_episode(counting_env())


def test_edge_violation_names_both_units(counting_env):
    graph = PolicyGraph({"a": lambda o, c: Delegate("c"), "b": always(0), "c": always(0)},
                        [("a", "b")], root="a")
    with pytest.raises(GraphError, match="unit `a` delegated to `c` but there is no edge a -> c"):
        Executor(graph).run_episode(counting_env())


def test_depth_limit_on_cycle(counting_env):
    # A -> B -> A -> ... never acts: the depth limit stops it.
    units = {"A": CallableUnit(lambda o, c: Delegate("B"), can_act=False),
             "B": CallableUnit(lambda o, c: Delegate("A"), can_act=False)}
    graph = PolicyGraph(units, [("A", "B"), ("B", "A")], root="A")
    with pytest.raises(GraphError, match="call depth limit 4 exceeded: A -> B -> A -> B -> A"):
        Executor(graph, max_depth=4).run_episode(counting_env())


def test_depth_limit_return_policy_stays_bounded(counting_env):
    # A always delegates to B; B calls A until an A has returned to it, then acts.
    def a(obs, ctx):
        return Delegate("B")

    def b(obs, ctx):
        return Delegate("A") if ctx.last_callee is None else 1

    graph = PolicyGraph({"A": a, "B": b}, [("A", "B"), ("B", "A")], root="A")
    result = Executor(graph, max_depth=3, on_depth_limit="return").run_episode(counting_env(length=3))
    assert result.length == 3
    assert [(r.unit, r.depth, r.ended) for r in result.trace] == [
        ("A", 0, "episode_end"), ("B", 1, "episode_end"), ("A", 2, "depth_limit")]
    assert result.acting == ["B"] * 3


def test_routing_loop_without_actions_is_bounded(counting_env):
    graph = PolicyGraph({"r": lambda o, c: Delegate("u"), "u": lambda o, c: RETURN}, [("r", "u")], root="r")
    with pytest.raises(GraphError, match="routing decisions without an environment action"):
        Executor(graph, max_decisions_per_step=10).run_episode(counting_env())


def test_discounted_call_rewards(counting_env):
    gamma = 0.5
    graph = two_level_graph(lambda o, c: [1.0], [always(0)], horizon=3)
    result = Executor(graph, gamma=gamma).run_episode(counting_env(length=7))
    calls = result.call_buffers["router"]
    assert [c.dt for c in calls] == [3, 3, 1]
    assert calls[0].reward == pytest.approx(1 + 0.5 + 0.25)
    assert calls[2].reward == pytest.approx(1.0)
    assert [c.done for c in calls] == [False, False, True]
    assert calls[1].s_call[0] == 3 and calls[1].s_return[0] == 6
    assert result.trace[0].reward == pytest.approx(7.0)


def test_effect_flag_reaches_caller(counting_env):
    flags = []

    def router(obs, ctx):
        flags.append(ctx.effect_achieved)
        return Delegate("u")

    graph = PolicyGraph({"r": router, "u": lambda o, c: Return(effect_achieved=True) if c.step >= 2 else 0},
                        [("r", "u")], root="r")
    Executor(graph).run_episode(counting_env(length=5))
    assert flags[:3] == [None, True, True]


def test_root_cannot_return(counting_env):
    graph = PolicyGraph({"a": lambda o, c: RETURN}, [], root="a")
    with pytest.raises(GraphError, match="root unit `a` returned"):
        Executor(graph).run_episode(counting_env())


def test_router_probabilities_give_decision_entropy(counting_env):
    graph = two_level_graph(lambda o, c: [0.0, 0.0], [always(0), always(1)], horizon=5)
    result = Executor(graph).run_episode(counting_env(length=10))
    m = trace_metrics([result], ["s0", "s1"])
    assert m["decision_entropy"] == pytest.approx(np.log(2))
    assert m["call_duration_mean"] == 5.0


def test_torch_and_sb3_like_units(counting_env):
    import torch

    from synth.graph import as_unit
    from synth.graph.graph import SB3Unit, TorchUnit

    lin = torch.nn.Linear(1, 3)
    with torch.no_grad():
        lin.weight.zero_()
        lin.bias.copy_(torch.tensor([0.0, 0.0, 5.0]))
    assert isinstance(as_unit(lin), TorchUnit)

    class FakeSB3:
        def predict(self, obs, deterministic=True):
            return np.int64(1), None

    assert isinstance(as_unit(FakeSB3()), SB3Unit)
    graph = PolicyGraph({"r": lambda o, c: Delegate("t") if c.last_callee is None else Delegate("s"),
                         "t": lin, "s": FakeSB3()}, [("r", "t"), ("r", "s")], root="r",
                        commitment={"t": (2, 2), "s": (0, 100)})
    env = counting_env(length=4)
    Executor(graph).run_episode(env)
    assert env.actions == [2, 2, 1, 1]


def test_metric_functions_by_hand():
    shares = usage_shares(["a", "a", "b", "b"], ["a", "b"])
    assert shares == {"a": 0.5, "b": 0.5}
    assert usage_entropy(shares) == pytest.approx(np.log(2))
    assert collapse_score(shares) == pytest.approx(0.0)
    assert collapse_score([0.9, 0.1, 0.0]) == pytest.approx(1 - usage_entropy([0.9, 0.1]) / np.log(3))
    assert switch_rate([["a", "b", "b"], ["b", "a"]]) == pytest.approx(2 / 5)


def test_call_due_marks_every_routing_decision_and_resolve_replaces_the_action(counting_env):
    env = counting_env(length=12)
    decisions = []

    def scores(obs, ctx):
        decisions.append(int(obs[0]))
        return [0.0, 1.0]

    graph = two_level_graph(scores, [always(0), always(0)], horizon=4)
    obs, _ = env.reset()
    session = Executor(graph).start(obs)
    due = []
    while not session.done:
        due.append(session.call_due)
        placeholder = session.act(obs)
        session.resolve(placeholder + 2)  # the batched caller's real action
        obs, reward, terminated, truncated, _ = env.step(2)
        session.observe(reward, obs, terminated, truncated)
    assert [t for t, d in enumerate(due) if d] == decisions == [0, 4, 8]
    assert env.actions == [2] * 12
    with pytest.raises(GraphError, match="resolve\\(\\) called before act\\(\\)"):
        Executor(graph).start(obs).resolve(1)
