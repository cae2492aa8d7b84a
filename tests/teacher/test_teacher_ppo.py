"""TeacherPPO's lean rollout collection against SB3's PPO: the same samples and parameters at a seed."""

import numpy as np
import pytest
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import DummyVecEnv

from synth.envs.minigrid import make_teacher_env
from synth.teacher.core import policy_kwargs
from synth.teacher.training import TeacherPPO
from synth.teacher.vec_env import ForkedVecEnv


class SB3PPO(PPO):
    """SB3's PPO as it is, but for oneDNN off while collecting, as TeacherPPO collects: with oneDNN off a
    convolution is ATen's im2col and an MKL GEMM, whose rounding under the default profile's MKL branch
    (COMPATIBLE, synth/numerics.py) is not oneDNN's (under MKL's AVX2 branch the two had coincided)."""

    def collect_rollouts(self, *args, **kwargs):
        previous, torch.backends.mkldnn.enabled = torch.backends.mkldnn.enabled, False
        try:
            return super().collect_rollouts(*args, **kwargs)
        finally:
            torch.backends.mkldnn.enabled = previous


def model(cls, architecture, vec_env_cls=DummyVecEnv, **kwargs):
    # t_max 24: episodes are cut by the time limit inside the rollouts (SB3's timeout bootstrap)
    env = make_vec_env(make_teacher_env, n_envs=3, seed=0, vec_env_cls=vec_env_cls,
                       env_kwargs={"env_id": "MiniGrid-KeyCorridorS3R1-v0", "t_max": 24})
    return cls("MlpPolicy", env, n_steps=64, batch_size=64, n_epochs=2, ent_coef=0.01,
               policy_kwargs=policy_kwargs(architecture), seed=0, device="cpu", verbose=0, **kwargs)


def train_twice(cls, architecture, **kwargs):
    m = model(cls, architecture, **kwargs)
    buffers = []
    for _ in range(2):  # two updates: the second collects with the once-updated policy
        m.learn(3 * 64, reset_num_timesteps=False)
        b = m.rollout_buffer
        buffers.append([b.actions.copy(), b.log_probs.copy(), b.values.copy(), b.rewards.copy(), b.advantages.copy()])
    params = [p.detach().clone() for p in m.policy.parameters()]
    m.get_env().close()
    return buffers, params, m


def test_channels_first_minibatches_change_only_float_rounding():
    """channels_first=True: the CNN's minibatches laid out channels-first, the same tensors, so the
    same first rollout and parameters to float rounding (bit-identical without it, the test below)."""
    (b_sb3, p_sb3, _) = train_twice(SB3PPO, "cnn")
    (b_ours, p_ours, m) = train_twice(TeacherPPO, "cnn", channels_first=True)
    assert type(m.rollout_buffer).__name__ == "ChannelsFirstRolloutBuffer"
    obs = m.rollout_buffer._get_samples(np.arange(8)).observations
    assert obs.shape == (8, 7, 7, 3) and obs.permute(0, 3, 1, 2).is_contiguous()
    np.testing.assert_array_equal(obs.numpy(), m.rollout_buffer.observations[np.arange(8)].reshape(8, 7, 7, 3))
    np.testing.assert_array_equal(b_sb3[0][0], b_ours[0][0])  # the first rollout: before any update
    for p, q in zip(p_sb3, p_ours):
        torch.testing.assert_close(p, q, atol=1e-5, rtol=1e-4)


@pytest.mark.parametrize("architecture", ["cnn", "mlp"])
def test_teacher_ppo_trains_exactly_as_sb3_ppo(architecture):
    """The default (channels_first=False): bit-identical to SB3's PPO (its own collection and update,
    in-process and with the envs split over a forked worker), the same logged training scalars."""
    runs = []
    for cls, vec_env_cls in ((SB3PPO, DummyVecEnv), (TeacherPPO, DummyVecEnv), (TeacherPPO, ForkedVecEnv)):
        m = model(cls, architecture, vec_env_cls)
        if cls is TeacherPPO:
            assert m._lean_applies()
        buffers = []
        for _ in range(2):  # two updates: the second collects with the once-updated policy
            m.learn(3 * 64, reset_num_timesteps=False)
            b = m.rollout_buffer
            buffers.append([b.actions.copy(), b.log_probs.copy(), b.values.copy(), b.rewards.copy(),
                            b.advantages.copy()])
        params = [p.detach().clone() for p in m.policy.parameters()]
        logged = {k: v for k, v in m.logger.name_to_value.items() if k.startswith("train/")}
        runs.append((buffers, params, [dict(e) for e in m.ep_info_buffer], m.num_timesteps, logged))
        m.get_env().close()
    b_sb3, p_sb3, ep_sb3, n_sb3, log_sb3 = runs[0]
    assert len(ep_sb3) > 0 and len(log_sb3) >= 8
    for b_ours, p_ours, ep_ours, n_ours, log_ours in runs[1:]:
        assert n_sb3 == n_ours
        assert [(e["r"], e["l"]) for e in ep_sb3] == [(e["r"], e["l"]) for e in ep_ours]
        for x, y in zip(b_sb3, b_ours):
            for u, v in zip(x, y):
                np.testing.assert_array_equal(u, v)
        for p, q in zip(p_sb3, p_ours):
            assert torch.equal(p, q)
        assert log_ours == log_sb3


def test_lean_vec_step_returns_what_dummy_vec_env_step_returns():
    from synth.teacher.training import _vec_step

    envs = [make_vec_env(make_teacher_env, n_envs=3, seed=0, env_kwargs={"env_id": "MiniGrid-KeyCorridorS3R1-v0", "t_max": 7})
            for _ in range(2)]
    for e in envs:
        e.reset()
    rng, ends = np.random.default_rng(0), 0
    for _ in range(30):  # t_max 7: several episodes end by the time limit inside the loop
        actions = rng.integers(0, 7, size=3)
        (o1, r1, d1, i1), (o2, r2, d2, i2) = envs[0].step(actions), _vec_step(envs[1], actions)
        np.testing.assert_array_equal(o1, o2)
        np.testing.assert_array_equal(r1, r2)
        np.testing.assert_array_equal(d1, d2)
        for a, b in zip(i1, i2):
            assert a.keys() == b.keys() and a.get("TimeLimit.truncated") == b.get("TimeLimit.truncated")
            if "terminal_observation" in a:
                np.testing.assert_array_equal(a["terminal_observation"], b["terminal_observation"])
                assert (a["episode"]["r"], a["episode"]["l"]) == (b["episode"]["r"], b["episode"]["l"])
                ends += 1
        i2[0]["mutated"] = True  # the returned dicts are not the ones the next step writes into
        assert "mutated" not in _vec_step(envs[1], actions)[3][0]
        envs[0].step(actions)
    assert ends >= 6
