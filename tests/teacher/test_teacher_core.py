"""The teacher's pure parts: networks, wrapper, action choice, batched episodes, D's arrays."""

from __future__ import annotations

import os

import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env

from synth.errors import ConfigError
from synth.pipeline.config import build_config
from synth.teacher.config import TeacherConfig
from synth.envs.minigrid import make_teacher_env
from synth.teacher.core import (
    HIDDEN_DIM, MemorylessMLP, dataset_arrays, PaperCNN, choose_actions, policy_actor, policy_kwargs,
    probs_and_hidden, run_episodes,
)


@pytest.mark.filterwarnings("ignore:.*different from the unwrapped version")
def test_egocentric_image_is_a_valid_env_with_raw_codes():
    env = make_teacher_env("KeyCorridorS3R3", 200)
    check_env(env, skip_render_check=True)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (7, 7, 3) and obs.dtype == np.uint8
    assert env.observation_space.contains(obs)
    assert env.unwrapped.max_steps == 200


def test_paper_cnn_has_the_papers_layers_and_no_extra_hidden_layers():
    env = make_vec_env(make_teacher_env, n_envs=1, env_kwargs={"env_id": "KeyCorridorS3R1", "t_max": 50})
    model = PPO("MlpPolicy", env, policy_kwargs=policy_kwargs("cnn"), n_steps=64, batch_size=64, device="cpu")
    extractor = model.policy.features_extractor
    assert isinstance(extractor, PaperCNN)
    convs = [m for m in extractor.modules() if isinstance(m, torch.nn.Conv2d)]
    assert [(c.out_channels, c.kernel_size) for c in convs] == [(16, (2, 2)), (32, (2, 2))]
    assert extractor.fc[0].out_features == HIDDEN_DIM
    assert model.policy.action_net.in_features == HIDDEN_DIM and model.policy.action_net.out_features == 7
    assert model.policy.mlp_extractor.latent_dim_pi == HIDDEN_DIM  # heads sit directly on fc64
    # SB3 must neither transpose nor rescale the codes.
    assert type(model.env).__name__ == "DummyVecEnv"
    obs = np.stack([make_teacher_env("KeyCorridorS3R1", 50).reset(seed=s)[0] for s in range(3)])
    probs, hidden = probs_and_hidden(model.policy, obs)
    assert probs.shape == (3, 7) and hidden.shape == (3, HIDDEN_DIM)
    np.testing.assert_allclose(probs.sum(axis=1), 1.0, atol=1e-6)
    with torch.no_grad():
        manual = extractor.fc(extractor.conv(torch.as_tensor(obs, dtype=torch.float32).permute(0, 3, 1, 2)))
    np.testing.assert_allclose(hidden, manual.numpy(), atol=1e-6)


def test_memoryless_mlp_maps_an_observation_to_64_units():
    space = make_teacher_env("MemoryS13", 200).observation_space
    net = MemorylessMLP(space)
    assert net(torch.zeros(5, 7, 7, 3)).shape == (5, HIDDEN_DIM)


def test_sampled_actions_follow_the_probabilities_and_greedy_takes_the_argmax():
    probs = np.tile(np.array([[0.1, 0.0, 0.6, 0.3]]), (20_000, 1))
    drawn = choose_actions(probs, "sampled", np.random.default_rng(0))
    freq = np.bincount(drawn, minlength=4) / len(drawn)
    np.testing.assert_allclose(freq, probs[0], atol=0.015)
    assert freq[1] == 0
    assert (choose_actions(probs, "greedy", np.random.default_rng(0)) == 2).all()


def test_run_episodes_keeps_episode_order_and_lengths():
    def always_left(obs):  # never succeeds: every episode is truncated at T_max
        return np.zeros(len(obs), dtype=int), {"marker": obs[:, 0, 0, 0]}

    t_max = 7
    eps = run_episodes(lambda: make_teacher_env("KeyCorridorS3R1", t_max), always_left, [5, 6, 7, 8, 9],
                       n_parallel=3, record=True)
    assert eps.episode_seed.tolist() == [5, 6, 7, 8, 9]
    assert eps.episode_length.tolist() == [t_max] * 5
    assert not eps.episode_success.any() and eps.frames == 5 * t_max
    assert eps.steps["obs"].shape == (5 * t_max, 7, 7, 3)
    first, _ = make_teacher_env("KeyCorridorS3R1", t_max).reset(seed=7)
    np.testing.assert_array_equal(eps.steps["obs"][2 * t_max], first)  # episode 2 starts at row 14


def test_dataset_arrays_mark_episode_boundaries():
    env_fn = lambda: make_teacher_env("KeyCorridorS3R1", 5)
    policy = PPO("MlpPolicy", make_vec_env(env_fn, 1), policy_kwargs=policy_kwargs("cnn"), device="cpu").policy
    from synth.envs.minigrid import carried_object

    eps = run_episodes(env_fn, policy_actor(policy, "sampled", np.random.default_rng(0), True), [0, 1, 2],
                       n_parallel=2, record=True, probe=carried_object)
    d = dataset_arrays(eps)
    n = eps.frames
    assert d["obs"].shape == (n, 7, 7, 3) and d["probs"].shape == (n, 7) and d["hidden"].shape == (n, 64)
    assert d["episode_starts"].sum() == 3 and d["episode_starts"][0]
    assert d["step_index"].tolist() == [0, 1, 2, 3, 4] * 3
    assert d["episode_index"].tolist() == [0] * 5 + [1] * 5 + [2] * 5
    assert (d["probs"][np.arange(n), d["actions"]] > 0).all()


def test_config_validation_names_the_key():
    with pytest.raises(ConfigError, match="batch_size: expected at most n_steps \\* n_envs = 64"):
        TeacherConfig(n_steps=8, n_envs=8, batch_size=256)
    with pytest.raises(ConfigError, match=r"teacher.curriculum\[0\]: unknown env id `KeyCoridorS3R3`"):
        build_config(TeacherConfig, {"curriculum": [{"env_id": "KeyCoridorS3R3", "steps": 10}]}, "teacher")
    with pytest.raises(ConfigError, match="architecture"):
        build_config(TeacherConfig, {"architecture": "lstm"}, "teacher")
    cfg = build_config(TeacherConfig, {"curriculum": [{"env_id": "KeyCorridorS3R1", "steps": 10},
                                                      {"env_id": "KeyCorridorS3R3", "steps": 5}]}, "teacher")
    assert cfg.total_timesteps == 15 and cfg.phase_ends == (10, 15)
    assert TeacherConfig().total_timesteps == 3_000_000  # the paper's budget by default
    with pytest.raises(ConfigError, match="env_workers: expected 0, 1 or auto, got 2"):
        build_config(TeacherConfig, {"env_workers": 2}, "teacher")
    with pytest.raises(ConfigError, match="env_workers: 1 splits a `dummy` vec_env"):
        TeacherConfig(env_workers=1, vec_env="subproc")
    assert TeacherConfig(vec_env="subproc").workers() == 0 and TeacherConfig(env_workers=0).workers() == 0
    # auto: from the free cores (tests/pipeline/test_cores.py); without the load, from the share alone
    assert TeacherConfig().workers(load=False) == int(len(os.sched_getaffinity(0)) >= 2)
