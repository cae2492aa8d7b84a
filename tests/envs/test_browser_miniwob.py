"""MiniWoB++ pages on BrowserEnv: real Chromium, the miniwob wheel's own pages and rewards.

One env per task family is shared by the module's tests (a Chromium launch each).
"""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from synth.envs import BROWSER_VARIANTS, MINIWOB_NAMES
from synth.envs.browser.agents import MiniWoBScriptedAgent, run_episode
from synth.envs.browser.miniwob import MINIWOB_TASKS, miniwob_html, parse_fields
from synth.errors import ConfigError

pytestmark = [pytest.mark.browser, pytest.mark.usefixtures("warm_driver")]


@pytest.fixture(scope="module")
def envs():
    """``envs(id, **kwargs)``: one env per (id, kwargs) for the whole module, closed at its end."""
    made = {}

    def get(name, **kwargs):
        key = (name, tuple(sorted(kwargs.items())))
        if key not in made:
            made[key] = gym.make(f"BrowserEnv-MiniWoB-{name}-v0", **kwargs)
        return made[key]

    yield get
    for env in made.values():
        env.close()


def _action(env, name):
    return env.unwrapped.codec.names().index(name)


def test_registered_ids_are_the_documented_tasks():
    assert MINIWOB_NAMES == tuple(MINIWOB_TASKS) and len(MINIWOB_NAMES) >= 10
    for name in MINIWOB_NAMES:
        assert f"BrowserEnv-MiniWoB-{name}-v0" in BROWSER_VARIANTS
        assert f"BrowserEnv-MiniWoB-{name}-v0" in gym.registry
        assert (miniwob_html() / "miniwob" / f"{name}.html").is_file()
    assert {s.family for s in MINIWOB_TASKS.values()} == {"click", "choose", "focus", "type", "widget"}


def test_bad_miniwob_arguments_are_config_errors():
    with pytest.raises(ConfigError, match="Did you mean: `click-button`"):
        gym.make("BrowserEnv-v0", task="miniwob", miniwob_task="click-buton")
    with pytest.raises(ConfigError, match="miniwob_clock"):
        gym.make("BrowserEnv-MiniWoB-click-test-v0", miniwob_clock="cpu")
    with pytest.raises(ConfigError, match="utterance_in_obs needs task='miniwob'"):
        gym.make("BrowserEnv-v0", utterance_in_obs=True)


def test_fields_are_read_from_the_instruction():
    assert parse_fields("enter-text", 'Enter "Kasie" into the text field and press Submit.') == {"target": "Kasie"}
    assert parse_fields("focus-text-2", "Focus into the 3rd input textbox.") == {"target": "3"}
    assert parse_fields("click-checkboxes", "Select nothing and click Submit.") == {}
    assert parse_fields("click-button", "something else") == {}


# One solved episode per family, by the scripted agent through the ordinary actions: the
# page's reward, time-scaled by the step clock (1 - steps / max_steps). Seed 0 each.
SOLVED = {
    "click-button": 8,
    "click-checkboxes": 24,
    "focus-text-2": 4,
    "login-user": 18,
    "click-dialog": 7,
}


@pytest.mark.parametrize("name", sorted(SOLVED))
def test_check_env_and_a_solved_episode_per_family(envs, name):
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = envs(name)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
        sb3_check_env(env.unwrapped, warn=True)
    assert [str(w.message) for w in caught] == []
    rewards = []
    result = run_episode(env, MiniWoBScriptedAgent(env), seed=0,
                         on_step=lambda o, i, a, r: rewards.append((r, i)))
    final, info = rewards[-1]
    horizon = MINIWOB_TASKS[name].max_steps
    assert result["success"] and info["is_success"] and not result["warnings"]
    assert info["miniwob"]["done"] and info["miniwob"]["raw_reward"] == 1.0
    assert info["miniwob"]["time_proportional"]
    assert result["steps"] == SOLVED[name]
    assert final == pytest.approx(1.0 - SOLVED[name] / horizon)
    assert all(r == 0.0 for r, _ in rewards[:-1])  # the page rewards the end only
    assert info["utterance"] and info["blocked_requests"] == 0


def test_wrong_answer_ends_the_episode_with_the_pages_penalty(envs):
    env = envs("click-test-2", utterance_in_obs=True)
    _, info = env.reset(seed=3)
    wrong = "#subbtn2" if info["fields"]["target"] == "ONE" else "#subbtn"
    x, y, w, h = env.unwrapped.element_rect(wrong)
    agent = MiniWoBScriptedAgent(env)
    for a in agent._nav._moves_to(x + w / 2, y + h / 2):
        assert env.step(a)[2:4] == (False, False)
    _, reward, term, trunc, info = env.step(_action(env, "click"))
    assert (reward, term, trunc, info["is_success"]) == (-1.0, True, False, False)
    assert info["miniwob"]["raw_reward"] == -1.0


def test_timeout_is_the_pages_and_truncates(envs):
    env = envs("click-test-2", utterance_in_obs=True)
    env.reset(seed=4)
    horizon = env.unwrapped.max_steps
    for _ in range(horizon - 1):
        _, reward, term, trunc, info = env.step(_action(env, "move_up"))
        assert (reward, term, trunc) == (0.0, False, False)
    _, reward, term, trunc, info = env.step(_action(env, "move_up"))
    assert (reward, term, trunc, info["is_success"]) == (-1.0, False, True, False)
    assert info["miniwob"]["reason"] == "timed out" and info["miniwob"]["done"]


def test_same_seed_same_instance_and_the_utterance_in_the_observation(envs):
    env = envs("click-test-2", utterance_in_obs=True)
    # The page places its two buttons at random: the seed fixes where.
    a, ia = env.reset(seed=11)
    rects = [env.unwrapped.element_rect("#subbtn2")]
    b, ib = env.reset(seed=11)
    rects.append(env.unwrapped.element_rect("#subbtn2"))
    c, ic = env.reset(seed=12)
    rects.append(env.unwrapped.element_rect("#subbtn2"))
    assert rects[0] == rects[1] != rects[2]
    assert set(a) == {"full", "utterance"} and env.observation_space.contains(a)
    assert a["utterance"] == ia["utterance"] == "Click button ONE." and ia["fields"] == {"target": "ONE"}
    assert np.array_equal(a["full"], b["full"]) and not np.array_equal(a["full"], c["full"])
    assert a["full"].shape == (210, 160, 3)


def test_wall_clock_reward_is_the_pages_own(envs):
    env = envs("click-test", miniwob_clock="wall")
    result = run_episode(env, MiniWoBScriptedAgent(env), seed=0)
    assert result["success"]
    assert 0.5 < result["return"] < 1.0  # the page's reward, scaled by the seconds it took


def test_miniwob_pages_stay_on_the_local_web(envs):
    env = envs("click-test", miniwob_clock="wall")
    _, info = env.reset(seed=0)
    assert info["url"] == "http://local.synth.test/miniwob/click-test.html"
    # The page asked for nothing outside the local web. (The proxy does refuse Chromium's own
    # background requests, e.g. a clock check on clients2.google.com: env.server.blocked.)
    assert info["blocked_requests"] == 0
    page = env.unwrapped._chromium.page
    out = page.evaluate(
        "async () => { try { await fetch('http://example.com/', {mode: 'no-cors'}); return 'reached'; }"
        " catch (e) { return 'failed'; } }"
    )
    assert out == "failed"
    assert env.step(0)[4]["blocked_requests"] == 1
