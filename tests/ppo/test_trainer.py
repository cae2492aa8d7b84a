"""GraphPPO on a real MiniGrid env: what it forwards, how calls and truncations reach the update."""

import numpy as np
import pytest
import torch

from synth.nets.policy import PolicyNet, RouterNet
from synth.envs.minigrid import make_teacher_env
from synth.ppo.config import PPOConfig
from synth.ppo.trainer import GraphPPO

ENV, SHAPE = "MiniGrid-KeyCorridorS3R1-v0", (7, 7, 3)


def trainer(k=3, horizon=4, t_max=30, n_envs=3, n_steps=20, fast_paths=True, **cfg):
    torch.manual_seed(0)
    cfg.setdefault("env_workers", 0)
    cfg.setdefault("batch_size", 32)
    config = PPOConfig(total_timesteps=n_envs * n_steps * 4, n_envs=n_envs, n_steps=n_steps,
                            imitation_coef=0.0, **cfg)
    units = [PolicyNet("cnn", SHAPE, 7) for _ in range(k)]
    return GraphPPO(RouterNet("cnn", SHAPE, k), units, lambda i: make_teacher_env(ENV, t_max), config, horizon,
                    fast_paths=fast_paths)


def count_rows(net, method="logits_and_value"):
    """Rows seen by every call of ``net.method`` (wrapped on the instance)."""
    rows, original = [], getattr(net, method)

    def counted(obs):
        rows.append(len(obs))
        return original(obs)

    setattr(net, method, counted)
    return rows


@pytest.mark.parametrize("fast_paths", [False, True])
def test_only_the_acting_unit_is_forwarded(fast_paths):
    tr = trainer(k=3, fast_paths=fast_paths)
    if fast_paths:  # the numpy copies count the rows each net's weights were applied to
        rows = [[] for _ in range(3)]
        router_rows = []
    else:
        rows = [count_rows(net) for net in tr.specialists]
        router_rows = count_rows(tr.router, "forward")
    buf = tr.collect()
    if fast_paths:
        rows = [[int(r)] for r in tr._fast_units.rows]
        router_rows = [int(tr._fast_router.rows[0])]
    steps = tr.cfg.n_envs * tr.cfg.n_steps
    for k in range(3):  # unit k saw exactly the rows it acted on
        assert sum(rows[k]) == int((buf["units"] == k).sum())
    assert sum(sum(r) for r in rows) == steps == tr.forwards["unit"] == tr.forwards["steps"]
    opened = len(buf["calls"]) + sum(len(c) for c in tr.open_calls)
    assert sum(router_rows) == tr.forwards["router"] == opened  # one router row per call, no more


def test_calls_cover_each_step_once_and_respect_the_horizon():
    tr = trainer(horizon=4, t_max=30)
    covered = np.zeros(tr.cfg.n_envs, int)
    for _ in range(3):
        buf = tr.collect()
        for call in buf["calls"]:
            assert 1 <= call.dt <= 4
            assert call.dt == 4 or call.episode_end
            covered[call.env] += call.dt
        assert all(len(c) <= 1 for c in tr.open_calls)  # at most the current call is open
    for i, session in enumerate(tr.sessions):  # the open call holds the steps since it began
        if tr.open_calls[i]:
            covered[i] += session.t - session.trace[-1].start_step
    assert covered.tolist() == [3 * tr.cfg.n_steps] * tr.cfg.n_envs


def test_a_call_straddling_two_rollouts_is_trained_with_the_current_router():
    tr = trainer(horizon=7, n_steps=10)
    tr.collect()
    straddling = [c[0] for c in tr.open_calls]
    with torch.no_grad():  # the router changes between the rollouts (as an update would change it)
        for p in tr.router.parameters():
            p.add_(0.3 * torch.randn_like(p))
    buf = tr.collect()
    assert any(c in buf["calls"] for c in straddling)
    route = tr._router_targets(buf["calls"])
    with torch.no_grad():
        logits, values = tr.router.logits_and_value(torch.as_tensor(route["obs"]))
    expected = torch.log_softmax(logits, -1).numpy()[np.arange(len(route["obs"])), route["choices"]]
    np.testing.assert_allclose(route["logp"], expected, rtol=1e-5)
    np.testing.assert_allclose(route["values"], values.numpy(), rtol=1e-5)


def test_truncation_is_not_termination_and_bootstraps_from_the_final_state():
    tr = trainer(k=2, t_max=6, n_steps=14)  # KeyCorridor is never solved in 6 random steps
    buf = tr.collect()
    assert buf["dones"].sum() >= tr.cfg.n_envs * 2 and not buf["terminated"].any()
    adv, returns = tr._unit_targets(buf)
    t, i = np.argwhere(buf["dones"])[0]
    unit = tr.specialists[buf["units"][t, i]]
    with torch.no_grad():
        v_final = unit.logits_and_value(torch.as_tensor(buf["next_obs"][t, i][None]))[1].item()
    expected = buf["rewards"][t, i] + tr.cfg.gamma * v_final - buf["values"][t, i]
    assert adv[t, i] == pytest.approx(expected, rel=1e-4, abs=1e-6)
    calls = [c for c in buf["calls"] if c.episode_end]
    assert calls and not any(c.terminated for c in calls)  # the router bootstraps there too


def test_update_reports_per_module_diagnostics_and_target_kl_stops_epochs():
    tr = trainer(k=2, n_epochs=4)
    stats = tr.update(tr.collect())
    for name in ("router", "unit0", "unit1"):
        for metric in ("approx_kl", "clip_fraction", "entropy", "value_loss"):
            assert np.isfinite(stats[f"{name}/{metric}"])
    assert stats["unit0/usage"] + stats["unit1/usage"] == pytest.approx(1.0)
    assert stats["router/usage0"] + stats["router/usage1"] == pytest.approx(1.0)
    tiny = trainer(k=2, n_epochs=4, target_kl=1e-9, learning_rate=1e-2)
    counts = [0]
    original = tiny._router_epoch
    tiny._router_epoch = lambda route, stats: (counts.__setitem__(0, counts[0] + 1), original(route, stats))
    tiny.update(tiny.collect())
    # approx KL is measured before each minibatch step (as CleanRL does): the first epoch sees the
    # rollout's own router (KL 0), the second sees it moved past target_kl, and no third runs
    assert counts[0] == 2


def test_anneal_lr_reaches_zero_on_the_last_update():
    tr = trainer(k=2, anneal_lr=True)
    tr.state.update = tr.cfg.updates - 1
    tr.update(tr.collect())
    assert all(g["lr"] == pytest.approx(tr.cfg.learning_rate / tr.cfg.updates) for o in tr.optimizers
               for g in o.param_groups)


def test_router_loss_hook_is_added_to_the_router_loss():
    # a hook rewarding the router's probability of unit 0 moves the router towards it; without it nothing does
    shares = {}
    for name, hook in (("none", None), ("unit0", lambda probs, choices: -50.0 * probs[:, 0].mean())):
        tr = trainer(k=3, horizon=2, n_steps=20, learning_rate=3e-3)
        tr.router_loss = hook
        obs = torch.as_tensor(tr.collect()["obs"].reshape(-1, *SHAPE))
        before = torch.softmax(tr.router(obs), -1)[:, 0].mean().item()
        stats = tr.update(tr.collect())
        shares[name] = torch.softmax(tr.router(obs), -1)[:, 0].mean().item() - before
        assert ("router_extra_loss" in stats) == (hook is not None)
    assert shares["unit0"] > 0.15 and shares["unit0"] > shares["none"] + 0.15


def test_a_forced_return_keeps_the_state_it_returned_in():
    # s_return of a call force-returned at k_max is the observation of the step where it ended (the
    # collection once kept a view of its rolling observation array: every forced call of an env read
    # as that env's last state, and the router bootstrapped from it)
    tr = trainer(k=3, horizon=4, n_envs=3, n_steps=20, t_max=200)
    tr.collect()
    buf = tr.collect()
    checked = 0
    for env in range(tr.cfg.n_envs):  # the next call starts in the state the previous one returned in
        calls = [c for c in buf["calls"] if c.env == env]
        for first, second in zip(calls, calls[1:]):
            if not first.episode_end:
                assert np.array_equal(first.s_return, second.obs)
                checked += 1
    assert checked >= 6


def test_the_stepper_process_changes_nothing_sampled(monkeypatch):
    from synth.ppo import config as ppo_config
    from synth.ppo.stepper import ForkedStepper

    runs = []
    for free in (False, True):  # env_workers auto resolved both ways: the same groups, so bit for bit
        monkeypatch.setattr(ppo_config, "env_worker_pays", lambda free=free: free)
        tr = trainer(k=3, horizon=4, n_envs=4, n_steps=15, env_workers="auto")
        assert isinstance(tr.stepper, ForkedStepper) == free and tr._groups == [(0, 2), (2, 4)]
        out = []
        for _ in range(2):
            buf = tr.collect()
            out.append((buf["actions"], buf["obs"], buf["rewards"], [c.s_return for c in buf["calls"]], tr.update(buf)))
        runs.append((out, tr.state_dict()["episode_seed"]))
        tr.close()
    (a, seed_a), (b, seed_b) = runs
    assert seed_a == seed_b
    for x, y in zip(a, b):
        for u, v in zip(x[:3], y[:3]):
            np.testing.assert_array_equal(u, v)
        assert all(np.array_equal(u, v) for u, v in zip(x[3], y[3]))
        assert x[4].keys() == y[4].keys()
        assert all(x[4][k] == y[4][k] or (np.isnan(x[4][k]) and np.isnan(y[4][k])) for k in x[4])


# -- learned early returns (k_min < k_max) ------------------------------------------------------

def test_k_min_equal_to_the_horizon_is_fixed_commitment():
    runs = []
    for k_min in (None, 4):
        tr = trainer(k=2, horizon=4, k_min=k_min)
        buf = tr.collect()
        runs.append((buf, tr.update(buf), tr.return_heads, len(tr.optimizers[0].param_groups[0]["params"])))
    (a, sa, ha, pa), (b, sb, hb, pb) = runs
    assert ha is None and hb is None and pa == pb and "decided" not in b
    for name in ("obs", "actions", "logp", "values", "rewards", "units"):
        np.testing.assert_array_equal(a[name], b[name])
    assert [(c.env, c.choice, c.dt) for c in a["calls"]] == [(c.env, c.choice, c.dt) for c in b["calls"]]
    assert sa.keys() == sb.keys() and all(sa[k] == sb[k] or (np.isnan(sa[k]) and np.isnan(sb[k])) for k in sa)
    assert sa["returns/forced_pct"] == 100.0 and sa["returns/chosen"] == 0


@pytest.mark.parametrize("bias, dt, ended", [(30.0, 2, "returned"), (-30.0, 6, "forced")])
def test_the_head_cannot_return_before_k_min_and_must_at_k_max(bias, dt, ended):
    tr = trainer(k=3, horizon=6, k_min=2, t_max=200, n_steps=24)
    with torch.no_grad():
        for head in tr.return_heads:
            head.weight.zero_()
            head.bias.fill_(bias)  # returns whenever it may, or never
    buf = tr.collect()
    done = [c for c in buf["calls"] if not c.episode_end]
    assert len(done) >= 6 and {c.dt for c in done} == {dt} and {c.ended for c in done} == {ended}
    stats = tr.update(buf)
    assert stats["returns/forced_pct"] == (100.0 if ended == "forced" else 0.0)
    assert (len(buf["return_rows"]) > 0) == (ended == "returned")


def test_return_log_probs_join_the_action_only_between_the_bounds():
    k_min, k_max = 2, 5
    tr = trainer(k=3, horizon=k_max, k_min=k_min, t_max=200, n_steps=20)
    buf = tr.collect()
    n, e = buf["units"].shape
    offset = np.full((n, e), -1)
    for env in range(e):  # a fresh trainer: every env's first call starts at t = 0, calls follow each other
        t = 0
        for call in [c for c in buf["calls"] if c.env == env] + [None]:
            dt = call.dt if call is not None else n - t
            offset[t:t + dt, env] = np.arange(dt)
            t += dt
    assert (offset >= 0).all() and (offset < k_max).all()
    np.testing.assert_array_equal(buf["decided"], offset >= k_min)
    with torch.no_grad():
        for t, env in np.ndindex(n, e):
            k = buf["units"][t, env]
            logits, _, ret = tr._unit_heads(k, torch.as_tensor(buf["obs"][t, env][None]))
            expected = torch.log_softmax(logits, -1)[0, buf["actions"][t, env]].item()
            if offset[t, env] >= k_min:
                expected += torch.nn.functional.logsigmoid(-ret)[0].item()
            assert buf["logp"][t, env] == pytest.approx(expected, abs=1e-5)
        for row in buf["return_rows"]:  # a return row: log beta of the unit that returned, in that state
            ret = tr._unit_heads(row["unit"], torch.as_tensor(row["obs"][None]))[2]
            assert row["logp"] == pytest.approx(torch.nn.functional.logsigmoid(ret)[0].item(), abs=1e-5)
    assert buf["return_rows"]
    before = [h.bias.item() for h in tr.return_heads]
    stats = tr.update(buf)
    assert [h.bias.item() for h in tr.return_heads] != before  # the head is trained with its unit
    assert 0 < stats["returns/forced_pct"] < 100 and np.isfinite(stats["unit0/return_prob"])


def test_env_workers_auto_takes_the_stepper_only_where_a_second_core_is_free(monkeypatch):
    import os

    from synth.errors import ConfigError
    from synth.ppo.stepper import ForkedStepper, Stepper
    from synth.pipeline import cores

    for n, busy, share, expected, stepper in ((1, 0.0, None, 0, Stepper), (2, 0.0, None, 1, ForkedStepper),
                                              (2, 1.0, None, 0, Stepper), (16, 3.0, None, 1, ForkedStepper),
                                              (16, 0.0, "1", 0, Stepper)):
        monkeypatch.setattr(os, "sched_getaffinity", lambda pid, n=n: set(range(n)))
        monkeypatch.setattr(cores, "busy_cores", lambda busy=busy: busy)
        if share is None:
            monkeypatch.delenv(cores.SHARE_ENV, raising=False)
        else:
            monkeypatch.setenv(cores.SHARE_ENV, share)
        assert PPOConfig(env_workers="auto").workers() == expected and PPOConfig().workers() == 0
        tr = trainer(k=2, n_envs=4, n_steps=5, env_workers="auto")
        assert type(tr.stepper) is stepper and tr.env_workers == expected
        assert len(tr._groups) == 2  # whichever way auto resolves
        tr.collect()
        tr.close()
    assert PPOConfig(env_workers=0).workers() == 0 and PPOConfig(env_workers=1).workers() == 1
    with pytest.raises(ConfigError, match="env_workers: expected 0, 1 or auto, got 2"):
        PPOConfig(env_workers=2)


def test_a_checkpoint_rebuilds_the_episodes_and_calls_in_flight():
    """state_dict between updates, loaded into a fresh trainer: the next rollout is the same, step for
    step (envs replayed, executor sessions with their open calls, RNG states)."""
    a = trainer(k=3, horizon=4, n_steps=25)
    for _ in range(2):  # 25-step rollouts: episodes (t_max 30) and calls (H 4) are open at the boundary
        a.update(a.collect())
        a.state.update += 1
    state = a.state_dict()
    assert state["episodes"] is not None and any(s["stack"][1:] for s in state["episodes"]["sessions"])
    b = trainer(k=3, horizon=4, n_steps=25)
    assert b.load_state_dict(state) is True
    buf_a, buf_b = a.collect(), b.collect()
    for name in ("obs", "actions", "logp", "values", "rewards", "dones", "units"):
        np.testing.assert_array_equal(buf_a[name], buf_b[name])
    calls = lambda buf: [(c.env, c.choice, c.dt, c.reward, c.ended) for c in buf["calls"]]  # noqa: E731
    assert calls(buf_a) == calls(buf_b) and buf_a["episodes"] == buf_b["episodes"]


def test_envs_that_cannot_be_replayed_resume_with_new_episodes(monkeypatch):
    """Where no checkpoint can hold the envs (Chromium, ViZDoom), a resume starts new episodes, as it says."""
    import synth.ppo.stepper as stepper

    monkeypatch.setattr(stepper, "replayable", lambda env: False)
    a = trainer(n_steps=10)
    a.update(a.collect())
    state = a.state_dict()
    assert state["episodes"] is None
    b = trainer(n_steps=10)
    assert b.load_state_dict(state) is False
    assert all(len(s.stack) == 1 and s.t == 0 for s in b.sessions)  # fresh episodes at the root


@pytest.mark.parametrize("workers", [0, 1])
def test_training_episodes_succeed_by_the_envs_own_rule(workers):
    """CartPole's success is its return reaching the reward threshold (475: the gymnasium family's rule,
    reported as ``info["is_success"]``); every CartPole step pays +1, so "a positive last reward", the
    fallback for envs without a rule (MiniGrid's success), would count every episode. Capped at 40 steps,
    none can succeed, in-process or through the forked stepper."""
    from synth.envs.families import make_stage_env

    config = PPOConfig(n_envs=2, n_steps=64, n_epochs=1, batch_size=64, env_workers=workers, imitation_coef=0.0)
    tr = GraphPPO(None, [PolicyNet("mlp", (4,), 2)], lambda i: make_stage_env("CartPole-v1", 40), config, horizon=1)
    episodes = tr.collect()["episodes"]
    tr.close()
    assert len(episodes) >= 3 and all(ret <= 40 for ret, _ in episodes)
    assert not any(success for _, success in episodes)
