"""The route-2 view of BrowserEnv: channel-first [0, 1] frames that pass Gymnasium's checker."""

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from synth.envs.browser_frames import ChannelFirstFrames


@pytest.mark.browser
def test_form_frames_pass_check_env_and_match_the_zoomed_crop(make_env):
    env = make_env("synth/BrowserEnv-Form-L1-Frames-v0")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env, skip_render_check=True)
    # the one warning a wrapper always draws ("different from the unwrapped version") is the point here
    assert [str(w.message) for w in caught if "unwrapped" not in str(w.message)] == []
    obs, info = env.reset(seed=1)
    assert obs.shape == (3, 96, 96) and obs.dtype == np.float32 and 0.0 <= obs.min() and obs.max() <= 1.0
    assert info["goal"]["form_id"]  # info passes through untouched
    raw = env.unwrapped._observe(env.unwrapped._frame)  # the zoomed (96, 96, 3) uint8 crop of the same frame
    np.testing.assert_allclose(obs, ChannelFirstFrames.observation(env, raw), atol=0)
    np.testing.assert_allclose(obs.transpose(1, 2, 0) * 255, raw, atol=1e-3)
