"""Route 2 on the fast path (issue #27): its forward passes are counted where collection forwards them
(the trainer's rows per unit and router), with the module hooks of ``ForwardCounter`` as the oracle,
and soft MoE forwards its K units as one stacked call with the arithmetic of K separate calls."""

import numpy as np
import pytest
import torch

from synth.nets.policy import PolicyNet, RouterNet, stackable, stacked_logits_and_values
from synth.ppo.pools import MixturePolicy, RoutedPolicy, counter_for
from synth.routing.config import RouteConfig
from synth.routing.stage import _agent

ENV, SHAPE, N_ACTIONS = "MiniGrid-KeyCorridorS3R1-v0", (7, 7, 3), 7


def agent(method: str, seed: int = 0, env_workers: int = 0):
    cfg = RouteConfig(k=3, horizon=3, n_envs=2, n_steps=12, n_epochs=1, batch_size=4096, total_timesteps=24,
                      t_max=200, env_id=ENV, method=method, eval_episodes=0, seed=seed, env_workers=env_workers)
    torch.manual_seed(seed)
    router, units = RouterNet("cnn", SHAPE, 3), [PolicyNet("cnn", SHAPE, N_ACTIONS) for _ in range(3)]
    meta = {"env_id": ENV, "t_max": cfg.t_max, "top_k": cfg.top_k if method == "topk" else None}
    return _agent(cfg, RoutedPolicy(router, units, method, cfg.horizon, meta["top_k"], meta), meta), router, units


@pytest.mark.parametrize("method, env_workers", [("hard", 0), ("hard", 1), ("soft", 0), ("topk", 0)])
def test_the_trainers_counts_equal_the_module_hooks(method, env_workers):
    """The rows the trainer counts in a rollout are the rows the units' and the router's encoders were
    called on, as hooks on them see it (hooks keep every forward in torch, one call per unit); with the
    envs in a forked stepper (``env_workers: 1``, two env groups forwarded in turn) as in-process."""
    ppo, router, units = agent(method, env_workers=env_workers)
    tr = ppo.trainer
    with counter_for(router, units) as fc:
        tr.collect()
    assert fc.rows["expert"] > 0 and fc.rows["router"] > 0
    assert (tr.forwards["unit"], tr.forwards["router"]) == (fc.rows["expert"], fc.rows["router"])
    if method == "hard":  # fixed commitment H=3: one router row per call
        assert fc.rows["expert"] == tr.forwards["steps"] == 24 and fc.rows["router"] < 24
    if method == "soft":  # every unit and the router on every step
        assert (fc.rows["expert"], fc.rows["router"]) == (3 * 24, 24)
    if method == "topk":
        assert (fc.rows["expert"], fc.rows["router"]) == (2 * 24, 24)
    ppo.close()


@pytest.mark.parametrize("method", ["hard", "soft"])
def test_the_fast_path_counts_what_the_hooked_torch_path_counts(method):
    """Two trainers of one seed, one watched by hooks (torch forwards), one not (hard routing on the numpy
    copies, soft MoE's stacked call): the same units chosen and acting, the same rows counted."""
    runs = []
    for watched in (True, False):
        ppo, router, units = agent(method, seed=3)
        tr = ppo.trainer
        fc = counter_for(router, units) if watched else None
        bufs = [tr.collect() for _ in range(2)]
        if fc is not None:
            fc.close()
        if method == "hard":
            assert tr._numpy_units is (not watched)
        runs.append(([b["units"] for b in bufs], [b["actions"] for b in bufs], dict(tr.forwards)))
        ppo.close()
    (units_a, actions_a, fw_a), (units_b, actions_b, fw_b) = runs
    for a, b in zip(units_a + actions_a, units_b + actions_b):
        np.testing.assert_array_equal(a, b)
    assert fw_a == fw_b


def test_the_stacked_soft_moe_forward_is_k_separate_forwards():
    """Logits, values and every parameter's gradient of the stacked call equal those of K calls."""
    torch.manual_seed(0)
    units = [PolicyNet("cnn", SHAPE, 5) for _ in range(4)]
    router = RouterNet("cnn", SHAPE, 4)
    obs = torch.randint(0, 8, (6, *SHAPE), dtype=torch.uint8)
    assert stackable(units)
    logits, values = stacked_logits_and_values(units, obs)
    for k, unit in enumerate(units):
        ref_logits, ref_value = unit.logits_and_value(obs)
        torch.testing.assert_close(logits[:, k], ref_logits, atol=1e-5, rtol=1e-5)
        torch.testing.assert_close(values[:, k], ref_value, atol=1e-5, rtol=1e-5)
    stacked, loop = MixturePolicy(router, units), MixturePolicy(router, units, batched=False)
    assert stacked.batched and not loop.batched
    grads = []
    for mix in (stacked, loop):
        logp, value = mix.logits_and_value(obs)
        loss = (logp * torch.arange(5.0)).sum() + value.square().sum()
        grads.append(torch.autograd.grad(loss, [p for u in units for p in u.parameters()]))
    for g_stacked, g_loop in zip(*grads):
        torch.testing.assert_close(g_stacked, g_loop, atol=1e-5, rtol=1e-4)


def test_units_of_other_shapes_or_kinds_are_not_stacked():
    assert not stackable([PolicyNet("mlp", SHAPE, 5), PolicyNet("mlp", SHAPE, 5)])
    assert not stackable([PolicyNet("nature", (4, 36, 36), 5), PolicyNet("nature", (4, 36, 36), 5)])
    assert not stackable([PolicyNet("cnn", SHAPE, 5), PolicyNet("cnn", SHAPE, 5, width=2.0)])
    assert not stackable([PolicyNet("cnn", SHAPE, 5), PolicyNet("cnn", SHAPE, 4)])
    assert not MixturePolicy(RouterNet("cnn", SHAPE, 2), [PolicyNet("cnn", SHAPE, 5)] * 2, top_k=1).batched
