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


@pytest.mark.browser
def test_hint_level_shows_the_target_in_the_field_and_the_expert_recovers_from_a_wrong_token(make_env):
    from synth.envs.browser.agents import FormExpert

    env = make_env("synth/BrowserEnv-Form-L1-Hint-Frames-v0", max_steps=80)
    expert = FormExpert(env)
    names = expert.names
    obs, info = env.reset(seed=3)
    target = info["goal"]["values"]["name"]
    wrong = next(n for n in names if n.startswith("type:") and n != f"type:{target}")
    page = env.unwrapped._chromium.page
    assert page.evaluate("() => document.getElementById('name').placeholder") == target
    acts = []
    while names[a := expert.act(obs, info)] != f"type:{target}":  # the expert walks to the field, clicks it
        acts.append(names[a])
        obs, _, term, trunc, info = env.step(a)
        assert not (term or trunc)
    assert acts[-1] == "click" and info["focus"]["name"] == "name"
    # off the expert's own path: the wrong token, then a click at the field's centre (the caret lands
    # inside the centred text, where Backspace alone cannot clear it)
    for name in (wrong, "click"):
        obs, _, _, _, info = env.step(names.index(name))
    assert page.evaluate("() => document.getElementById('name').value") == wrong[5:]
    acts = []
    done = False
    while not done:
        a = expert.act(obs, info)
        acts.append(names[a])
        obs, reward, term, trunc, info = env.step(a)
        done = term or trunc
    assert info["is_success"] and reward > 0
    assert "move_right" in acts and acts.count("key:Backspace") == len(wrong) - 5 and f"type:{target}" in acts
    plain = make_env("synth/BrowserEnv-Form-L1-Frames-v0")
    plain.reset(seed=3)
    assert plain.unwrapped._chromium.page.evaluate("() => document.getElementById('name').placeholder") == ""
