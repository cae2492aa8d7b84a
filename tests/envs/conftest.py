"""Fixtures for the BrowserEnv tests: real Chromium, every env closed afterwards."""

from __future__ import annotations

import os
import uuid

import gymnasium as gym
import pytest

import synth.envs  # noqa: F401  (registers the ids)

#: Set before any browser starts: every BrowserEnv this test session makes (in this process,
#: a vector env's workers, a subprocess) names its profile folder with it, and every process
#: of its Chromium carries that folder on its command line; so the leak checks
#: (``test_browser_env.chromium_pids``) count this session's processes only, not another
#: job's Chromium beside it.
os.environ.setdefault("SYNTH_BROWSERENV_LABEL", "t" + uuid.uuid4().hex[:12])


@pytest.fixture
def make_env():
    """``make_env(id, **kwargs)``: like ``gym.make``; every env is closed after the test."""
    envs = []

    def _make(env_id="BrowserEnv-v0", **kwargs):
        env = gym.make(env_id, **kwargs)
        envs.append(env)
        return env

    yield _make
    for env in envs:
        env.close()


@pytest.fixture(scope="session")
def warm_driver():
    """Keep one env alive for the session so the shared Playwright driver is not restarted
    between tests (each restart costs ~0.5 s); tests that count processes compare deltas."""
    env = gym.make("BrowserEnv-v0")
    yield env
    env.close()
