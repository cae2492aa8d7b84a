"""The route and route_evaluate stages: real training on a small MiniGrid task, counted forwards, traces."""

from types import SimpleNamespace

import numpy as np
import pytest

from synth.artifacts import load_json
from synth.errors import ConfigError
from synth.pipeline.config import build_config
from synth.pipeline.runner import load_pipeline, run_pipeline
from synth.routing.config import RouteConfig
from synth.ppo.episodes import EVAL_SEED
from synth.envs.makers import make_task_env
from synth.routing.stage import apply_switch_penalty

ENV, EPISODES = "Empty-5x5", 30

PIPELINE = """\
seed: 3
stages:
{nodes}
report:
  replication:
    section: "5.7"
    claims:
      - {{claim: "hard vs soft", kind: ratio, paper: 94.3, paper_text: "94.3%", rows: ["route:eval_hard", "route:eval_soft"]}}
"""


def _nodes(steps: int) -> str:
    out = []
    for method in ("hard", "soft", "topk"):
        out.append(f"  route_{method}: {{stage: route, method: {method}, env_id: {ENV}, total_timesteps: {steps}, "
                   "n_envs: 4, n_steps: 128, batch_size: 64, eval_every: 1024, checkpoint_every: 2}")
        out.append(f"  eval_{method}: {{stage: route_evaluate, inputs: {{policy: route_{method}}}, "
                   f"episodes: {EPISODES}, mode: sampled}}")
    return "\n".join(out)


@pytest.fixture(scope="module")
def routed(tmp_path_factory):
    root = tmp_path_factory.mktemp("route_runs")
    path = root / "route.yaml"
    path.write_text(PIPELINE.format(nodes=_nodes(6144)))
    pipe = load_pipeline(str(path), root=str(root / "runs"))
    return pipe, run_pipeline(pipe, quiet=True)


def _random_return(episodes: int, seed: int) -> float:
    env, rng, total = make_task_env(ENV, None), np.random.default_rng(0), 0.0
    for i in range(episodes):
        env.reset(seed=EVAL_SEED + seed * 10_000 + i)
        done = False
        while not done:
            _, r, terminated, truncated, _ = env.step(int(rng.integers(env.action_space.n)))
            total, done = total + r, terminated or truncated
    return total / episodes


@pytest.mark.slow
@pytest.mark.parametrize("method", ["hard", "soft", "topk"])
def test_each_method_learns_above_random(routed, method):
    _, runs = routed
    m = runs[f"eval_{method}"].metrics
    assert m["episodes"] == EPISODES
    assert m["return_mean"] > _random_return(EPISODES, seed=3) + 0.1


@pytest.mark.slow
@pytest.mark.parametrize("method, expert, router", [("hard", 1.0, None), ("soft", 6.0, 1.0), ("topk", 2.0, 1.0)])
def test_counted_forward_passes_per_step(routed, method, expert, router):
    _, runs = routed
    ev, tr = runs[f"eval_{method}"].metrics, runs[f"route_{method}"].metrics
    assert ev["expert_fp_per_step"] == expert and tr["expert_fp_per_step"] == expert
    if router is not None:
        assert ev["router_fp_per_step"] == router and tr["router_fp_per_step"] == router
    else:  # one router row per call: 1/H, plus the calls cut short by episode ends
        assert 0.1 <= tr["router_fp_per_step"] < 0.2
        assert ev["router_fp_per_step"] >= 0.1
    assert ev["params"] == tr["params"] == runs["route_hard"].metrics["params"]  # matched parameter budgets


@pytest.mark.slow
def test_hard_routing_trace_one_unit_per_call_of_h_steps(routed):
    _, runs = routed
    ev = runs["eval_hard"]
    h = ev.metrics["horizon"]
    for calls in load_json(ev.file("traces.json")):
        routed_calls = [c for c in calls if c["caller"] == "router"]
        assert sum(c["duration"] for c in routed_calls) == calls[0]["duration"]  # one active unit per step
        assert all(c["duration"] == h and c["ended"] == "forced" for c in routed_calls[:-1])
        assert routed_calls[-1]["ended"] == "episode_end"
    assert ev.metrics["switch_rate"] <= 1 / h
    assert ev.metrics["forced_return_pct"] == 100.0
    assert ev.metrics["usage_entropy"] >= 0 and len(ev.metrics["usage"]) == 6
    assert (ev.path / "call_durations.csv").is_file()


@pytest.mark.slow
def test_route_writes_curve_tensorboard_and_report(routed, tmp_path):
    from synth.report.core import build_report

    pipe, runs = routed
    run = runs["route_hard"]
    assert {"curve.csv", "student.pt", "student.json", "learning_curve.png"} <= {p.name for p in run.path.iterdir()}
    assert (run.path / "tb").is_dir()
    report = build_report(pipe, tmp_path).read_text()
    assert "Tables 5.8-5.10 analogues" in report and "| eval_topk | Empty-5x5 | Soft top-k |" in report
    assert runs["eval_soft"].key[:12] in report
    # Table 5.8-5.10 layouts with the chapter's numbers from paper.yaml (Table 5.9 is per method, any env)
    assert "| Empty-5x5 | fresh | Hard routing | 1.00 |" in report and "1.00 / 0.10 / 1.10 / 74.2" in report
    assert "Routing behaviour (Table 5.10 layout" in report and "calls at H (%)" in report
    # a routing-only pipeline (no `evaluate` node) has its report.replication verdicts, once
    assert report.count("## Replication verdicts (Section 5.7)") == 1 and "| hard vs soft | 94.3% |" in report


@pytest.mark.slow
def test_route_over_a_distilled_pool(tiny_runs, tmp_path):
    from synth.pipeline.registry import StageContext, get_stage

    _, runs = tiny_runs
    distill = runs["distill"]  # the synthesis route's graph: its specialists become the pool

    cfg = RouteConfig(method="hard", total_timesteps=512, n_envs=2, n_steps=64, batch_size=64, eval_episodes=0)
    ctx = StageContext(config=cfg, inputs={"pool": distill}, out=tmp_path, node="route_pool", key="test")
    metrics = get_stage("route").fn(ctx)
    meta = load_json(tmp_path / "student.json")
    assert metrics["k"] == distill.metrics["k"] == meta["k"] and meta["pool"] is True
    assert meta["env_id"] == load_json(distill.file("student.json"))["env_id"]
    assert metrics["expert_fp_per_step"] == 1.0


def test_switch_penalty_follows_each_env_across_rollouts_and_episodes():
    call = lambda env, choice, end=False: SimpleNamespace(env=env, choice=choice, episode_end=end, reward=1.0)  # noqa: E731
    last: dict[int, int] = {}
    first = [call(0, 1), call(1, 2), call(0, 1), call(0, 3, end=True), call(1, 2)]
    apply_switch_penalty(first, last, 0.5)
    assert [c.reward for c in first] == [1.0, 1.0, 1.0, 0.5, 1.0]
    second = [call(0, 4), call(1, 0)]  # env 0 starts a new episode; env 1 switches across the rollout boundary
    apply_switch_penalty(second, last, 0.5)
    assert [c.reward for c in second] == [1.0, 0.5]


def test_bad_route_config_is_one_line():
    with pytest.raises(ConfigError, match="method"):
        build_config(RouteConfig, {"method": "hardd"}, "route")
    with pytest.raises(ConfigError, match="Did you mean: `horizon`"):
        build_config(RouteConfig, {"horizn": 5}, "route")
    with pytest.raises(ConfigError, match="min_usage, max_usage"):
        RouteConfig(min_usage=0.5, max_usage=0.4)
    with pytest.raises(ConfigError, match="top_k: expected at most k=3"):
        RouteConfig(method="topk", k=3, top_k=4)
    with pytest.raises(ConfigError, match="k_min: expected 1 <= k_min <= horizon=10 or null, got 11"):
        RouteConfig(k_min=11)
    with pytest.raises(ConfigError, match="learned returns exist only under hard routing"):
        RouteConfig(method="soft", k_min=5)


def test_learned_returns_end_calls_between_k_min_and_k_max(tmp_path):
    from types import SimpleNamespace as NS

    from synth.pipeline.registry import StageContext, get_stage
    from synth.routing.config import RouteEvaluateConfig

    cfg = RouteConfig(method="hard", env_id=ENV, total_timesteps=256, n_envs=2, n_steps=64, batch_size=64,
                      horizon=6, k_min=2, eval_episodes=0, seed=2)
    m = get_stage("route").fn(StageContext(config=cfg, inputs={}, out=tmp_path, node="r", key="k"))
    assert m["k_min"] == 2 and m["chosen_returns"] > 0  # the heads start at a return about midway between the bounds
    assert 0 < m["forced_returns_pct"] < 100
    assert (tmp_path / "return_heads.pt").is_file()
    run = NS(file=lambda name: tmp_path / name, metrics=m, stage="route", path=tmp_path)
    # the executor runs the heads: every finished call ends chosen between the bounds or forced at k_max
    evs = {}
    for mode in ("sampled", "greedy"):
        ctx = StageContext(config=RouteEvaluateConfig(episodes=3, mode=mode, max_steps=200), inputs={"policy": run},
                           out=tmp_path / f"ev_{mode}", node="ev", key="k2")
        ev = evs[mode] = get_stage("route_evaluate").fn(ctx)
        assert ev["k_min"] == 2 and ev["chosen_calls"] + ev["forced_calls"] == ev["finished_calls"] > 0
        assert ev["forced_return_pct"] == pytest.approx(100 * ev["forced_calls"] / ev["finished_calls"])
        calls = [c for ep in load_json(tmp_path / f"ev_{mode}" / "traces.json") for c in ep if c["caller"]]
        assert all(2 <= c["duration"] <= 6 for c in calls if c["ended"] == "returned")
        assert all(c["duration"] == 6 for c in calls if c["ended"] == "forced")
    assert evs["sampled"]["chosen_calls"] > 0 and evs["sampled"]["forced_calls"] > 0  # heads near p = 1/5 per step
    assert evs["greedy"]["chosen_calls"] == 0  # greedy returns only where p > 0.5: none after 256 steps of training
    # the synthesis route's `evaluate` runs the same heads (a route run is a student: student.pt + return_heads.pt)
    from synth.finetune.config import EvaluateConfig

    meta = load_json(tmp_path / "student.json")
    student = NS(file=lambda name: tmp_path / name, metrics=m, stage="route", path=tmp_path)
    ctx = StageContext(config=EvaluateConfig(episodes=3, mode="sampled", both_modes=False, strip_frames=0),
                       inputs={"student": student, "teacher": None}, out=tmp_path / "evaluate", node="evaluate", key="k3")
    ev = get_stage("evaluate").fn(ctx)
    assert meta["k_min"] == 2 and ev["forced_return_pct"] < 100  # heads near p = 1/5 per step: many chosen returns
    calls = [c for ep in load_json(tmp_path / "evaluate" / "traces.json") for c in ep["calls"] if c["caller"]]
    assert {c["ended"] for c in calls} >= {"returned", "forced"}
    assert all(2 <= c["duration"] <= 6 for c in calls if c["ended"] != "episode_end")


def test_curve_evaluations_run_the_return_heads(tmp_path, monkeypatch):
    """The learning curve's periodic evaluations run the policy being trained: with learned returns its
    units' return heads end calls (issue #29: they ran every call to k_max, a policy never trained)."""
    from synth.pipeline.registry import StageContext, get_stage
    from synth.ppo.agent import PPO

    seen, original = [], PPO.evaluate

    def spy(self, *args, **kwargs):
        m = original(self, *args, **kwargs)
        seen.append((kwargs.get("return_heads", True), m))
        return m

    monkeypatch.setattr(PPO, "evaluate", spy)
    cfg = RouteConfig(method="hard", env_id=ENV, total_timesteps=128, n_envs=2, n_steps=64, batch_size=64,
                      horizon=6, k_min=2, eval_every=128, eval_episodes=2, eval_max_steps=60, seed=2)
    get_stage("route").fn(StageContext(config=cfg, inputs={}, out=tmp_path, node="r", key="k"))
    assert [heads for heads, _ in seen] == [True]
    assert seen[0][1]["k_min"] == 2 and seen[0][1]["finished_calls"] > 0


def test_reward_scale_scales_training_rewards_and_is_checked():
    with pytest.raises(ConfigError, match="reward_scale: expected a positive value, got 0"):
        RouteConfig(reward_scale=0)
    rewards = {}
    for scale in (1.0, 0.01):
        env = make_task_env("synth/VizdoomBasic-v0", None, scale)
        env.reset(seed=0)
        rewards[scale] = [env.step(0)[1] for _ in range(3)]  # no-op: the scenario's -1 per tic
        env.close()
    assert rewards[1.0] == [-4.0] * 3  # frame_skip 4
    assert rewards[0.01] == pytest.approx([-0.04] * 3)


@pytest.mark.slow
def test_route_on_vizdoom_with_the_chapters_cnn(tmp_path):
    text = ("stages:\n"
            "  route_t: {stage: route, method: topk, env_id: synth/VizdoomBasic-v0, architecture: nature, "
            "total_timesteps: 128, n_envs: 2, n_steps: 64, batch_size: 32, n_epochs: 1}\n"
            "  eval_t: {stage: route_evaluate, inputs: {policy: route_t}, episodes: 1}\n")
    (tmp_path / "vz.yaml").write_text(text)
    runs = run_pipeline(load_pipeline(str(tmp_path / "vz.yaml"), root=str(tmp_path / "runs")), quiet=True)
    m = runs["eval_t"].metrics
    assert m["expert_fp_per_step"] == 2.0 and m["router_fp_per_step"] == 1.0
    assert m["length_mean"] > 0 and load_json(runs["route_t"].file("student.json"))["obs_shape"] == [4, 84, 84]


@pytest.mark.slow
def test_soft_moe_distilled_into_a_hard_router_and_fine_tuned(routed):
    pipe, runs = routed
    extra = ("\n  distilled: {stage: route_distill, inputs: {soft: route_soft}, imitation_steps: 600, epochs: 5}\n"
             f"  tuned: {{stage: route, method: hard, env_id: {ENV}, inputs: {{start: distilled}}, total_timesteps: 512, "
             "n_envs: 2, n_steps: 64, batch_size: 64, eval_episodes: 0}\n")
    path = pipe.path.parent / "soft2hard.yaml"
    path.write_text(PIPELINE.format(nodes=_nodes(6144) + extra.rstrip("\n")))  # nodes go above the report block
    more = run_pipeline(load_pipeline(str(path), root=str(pipe.store.root)), quiet=True)
    assert more["route_soft"].key == runs["route_soft"].key  # the soft MoE is reused, not retrained
    m = more["distilled"].metrics
    assert m["states"] == 600 and m["imitation_accuracy"] >= 0.9  # an untrained router picks the dominant unit ~1/6
    meta = load_json(more["distilled"].file("student.json"))
    assert meta["method"] == "hard" and meta["distilled_from"] == "soft"
    tuned = more["tuned"].metrics
    assert tuned["expert_fp_per_step"] == 1.0 and tuned["params"] == runs["route_soft"].metrics["params"]


@pytest.mark.slow
def test_route_resumes_from_its_checkpoint(tmp_path, caplog):
    import logging

    import pandas as pd

    from synth.pipeline.registry import StageContext, get_stage

    def run(total):
        cfg = RouteConfig(method="hard", env_id=ENV, total_timesteps=total, n_envs=2, n_steps=64, batch_size=64,
                          checkpoint_every=2, log_every=1, eval_episodes=0, seed=4)
        return get_stage("route").fn(StageContext(config=cfg, inputs={}, out=tmp_path, node="r", key="k"))

    first = run(256)  # 2 updates, a curve row after each, a checkpoint after the second
    with caplog.at_level(logging.INFO, logger="synth"):
        second = run(512)  # the same work folder: goes on from update 2
    assert "resumed at update 2" in caplog.text
    assert (first["updates"], second["updates"], second["steps"]) == (2, 4, 512)
    assert list(pd.read_csv(tmp_path / "curve.csv")["update"]) == [1, 2, 3, 4]
    assert second["expert_fp_per_step"] == 1.0  # counters carried over the resume
    assert 0.1 <= second["router_fp_per_step"] < 0.2  # one router row per call of H=10 (episode starts add some)
