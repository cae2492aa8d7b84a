"""The shared-encoder router and the explicit parameter match (issue 16), on real networks."""

import pytest
import torch
from stable_baselines3 import PPO

from synth.nets.policy import PolicyNet, RouterNet, frozen_count, matched_width, param_count, router_size
from synth.envs.minigrid import make_teacher_env
from synth.teacher.core import policy_kwargs

SHAPE = (7, 7, 3)


def test_shared_encoder_router_trains_only_its_mlp_and_value_head():
    own = RouterNet("cnn", SHAPE, k=5, hidden=64)
    shared = RouterNet("cnn", SHAPE, k=5, hidden=64, shared_encoder=True)
    encoder = param_count(own.encoder)
    head = 64 * 64 + 64 + 64 * 5 + 5 + 64 + 1  # fc 64->64, fc 64->K, value 64->1
    assert param_count(own) == encoder + head and frozen_count(own) == 0
    assert param_count(shared) == head and frozen_count(shared) == encoder
    assert router_size("cnn", SHAPE, 5, 64, "shared") == router_size("cnn", SHAPE, 5, 64, "own") == encoder + head


def test_shared_encoder_is_the_teachers_and_stays_frozen_under_training():
    env = make_teacher_env("MiniGrid-KeyCorridorS3R1-v0", 20)
    teacher = PPO("MlpPolicy", env, policy_kwargs=policy_kwargs("cnn"), device="cpu", seed=0)
    env.close()
    router = RouterNet("cnn", SHAPE, k=2, shared_encoder=True)
    router.share_encoder(teacher.policy.features_extractor)
    obs = torch.randint(0, 6, (8, *SHAPE))
    with torch.no_grad():
        assert torch.equal(router.encoder(obs), teacher.policy.features_extractor(obs.float()))
    before = [p.clone() for p in router.encoder.parameters()]
    opt = torch.optim.Adam(router.parameters(), lr=0.1)
    logits, value = router.logits_and_value(obs)
    (logits.sum() + value.sum()).backward()
    opt.step()
    assert all(torch.equal(a, b) for a, b in zip(before, router.encoder.parameters()))
    with pytest.raises(ValueError, match="shared_encoder=False"):
        RouterNet("cnn", SHAPE, k=2).share_encoder(teacher.policy.features_extractor)


def test_pool_router_match_adds_the_routers_parameters():
    pool = 2 * param_count(PolicyNet("cnn", SHAPE, 7))
    target = pool + router_size("cnn", SHAPE, 2, 64, "own")
    wide_pool = PolicyNet("cnn", SHAPE, 7, matched_width("cnn", SHAPE, 7, pool))
    wide_all = PolicyNet("cnn", SHAPE, 7, matched_width("cnn", SHAPE, 7, target))
    assert abs(param_count(wide_pool) - pool) / pool < 0.02
    assert abs(param_count(wide_all) - target) / target < 0.02 and param_count(wide_all) > param_count(wide_pool)
