"""Fixtures for the BrowserEnv tests: real Chromium, every env closed afterwards."""

from __future__ import annotations

import gymnasium as gym
import pytest

import synth.envs  # noqa: F401  (registers the ids)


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
