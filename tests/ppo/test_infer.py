"""The collection's numpy forwards against the torch nets, and GraphPPO sampling the same with either."""

import numpy as np
import pytest
import torch

from synth.nets.policy import PolicyNet, RouterNet
from synth.envs.minigrid import make_teacher_env
from synth.ppo.config import PPOConfig
from synth.ppo.infer import NumpyConvNets, router_heads, unit_heads
from synth.ppo.trainer import GraphPPO

SHAPE = (7, 7, 3)


def obs_batch(n, seed=0):
    return np.random.default_rng(seed).integers(0, 11, (n, *SHAPE)).astype(np.uint8)


@pytest.mark.parametrize("units", [[0, 0, 1, 2, 3, 3, 4, 1], [2] * 5, [4]])
def test_each_row_goes_through_its_own_unit(units):
    torch.manual_seed(0)
    nets = [PolicyNet("cnn", SHAPE, 7) for _ in range(5)]
    fast = NumpyConvNets(nets, unit_heads)
    units = np.array(units)
    obs = obs_batch(len(units))
    logits, values = fast(obs, units)
    with torch.no_grad():
        for i, k in enumerate(units):
            expected_logits, expected_value = nets[k].logits_and_value(torch.as_tensor(obs[i:i + 1]))
            np.testing.assert_allclose(logits[i], expected_logits[0].numpy(), atol=1e-5)
            np.testing.assert_allclose(values[i, 0], expected_value[0].item(), atol=1e-5)
    assert fast.rows.tolist() == np.bincount(units, minlength=5).tolist()  # one unit's weights per row


def test_router_heads_and_refresh():
    torch.manual_seed(1)
    routers = [RouterNet("cnn", SHAPE, 4) for _ in range(2)]
    fast = NumpyConvNets(routers, router_heads)
    obs, units = obs_batch(6), np.array([0, 1, 1, 0, 1, 0])
    with torch.no_grad():
        for p in routers[1].parameters():  # a change after the copy is seen only after refresh()
            p.add_(0.05 * torch.randn_like(p))
        stale = fast(obs, units)[0]
        fast.refresh()
        logits, values = fast(obs, units)
        for i, k in enumerate(units):
            expected_logits, expected_value = routers[k].logits_and_value(torch.as_tensor(obs[i:i + 1]))
            np.testing.assert_allclose(logits[i], expected_logits[0].numpy(), atol=1e-5)
            np.testing.assert_allclose(values[i, 0], expected_value[0].item(), atol=1e-5)
        single = fast(obs)[0]  # no units: net 0 for every row
        np.testing.assert_allclose(single, routers[0](torch.as_tensor(obs)).numpy(), atol=1e-5)
    assert not np.allclose(stale[units == 1], logits[units == 1])


def test_other_architectures_keep_torch():
    assert NumpyConvNets.supports([PolicyNet("cnn", SHAPE, 7)])
    assert not NumpyConvNets.supports([PolicyNet("mlp", SHAPE, 7)])
    assert not NumpyConvNets.supports([PolicyNet("nature", (4, 84, 84), 3)])


def graph_ppo(fast_paths):
    torch.manual_seed(0)
    cfg = PPOConfig(total_timesteps=4 * 60, n_envs=4, n_steps=30, imitation_coef=0.0, batch_size=32, env_workers=0)
    units = [PolicyNet("cnn", SHAPE, 7) for _ in range(3)]
    return GraphPPO(RouterNet("cnn", SHAPE, 3), units, lambda i: make_teacher_env("MiniGrid-KeyCorridorS3R1-v0", 30),
                    cfg, horizon=4, fast_paths=fast_paths)


def test_numpy_and_torch_forwards_sample_the_same():
    """Two rollouts and updates at one seed: the same units, actions and calls with either forward path,
    log-probs and values equal to float rounding, and so the parameters after the updates."""
    runs = []
    for fast_paths in (False, True):
        tr = graph_ppo(fast_paths)
        bufs = []
        for _ in range(2):
            buf = tr.collect()
            tr.update(buf)
            bufs.append(buf)
        runs.append((bufs, [p.detach().clone() for m in tr.modules for p in m.parameters()]))
        tr.close()
    (ref, ref_params), (fast, fast_params) = runs
    for a, b in zip(ref, fast):
        for key in ("units", "actions", "rewards", "dones"):
            np.testing.assert_array_equal(a[key], b[key])
        np.testing.assert_allclose(a["logp"], b["logp"], atol=1e-5)
        np.testing.assert_allclose(a["values"], b["values"], atol=1e-5)
        assert [(c.env, c.choice, c.dt) for c in a["calls"]] == [(c.env, c.choice, c.dt) for c in b["calls"]]
    for p, q in zip(ref_params, fast_params):
        torch.testing.assert_close(p, q, atol=1e-4, rtol=1e-4)


def test_nets_watched_by_forward_hooks_are_forwarded_in_torch():
    """A forward-pass counter (route 2's ForwardCounter hooks the encoders) sees every acting row."""
    tr = graph_ppo(True)
    rows = []
    handles = [net.encoder.register_forward_hook(lambda m, args, out: rows.append(len(args[0])))
               for net in tr.specialists]
    buf = tr.collect()
    assert sum(rows) == buf["units"].size and tr._fast_units.rows.sum() == 0
    for h in handles:
        h.remove()
    tr.collect()  # unwatched again: numpy
    assert tr._fast_units.rows.sum() == buf["units"].size
    tr.close()
