"""One PPO dataclass: the fine-tuning, route-2 and browser-teacher stage configs extend PPOConfig, so its
fields, checks and docs are declared once and each stage changes only its defaults."""

import dataclasses

import pytest

from synth.errors import ConfigError
from synth.finetune.config import FinetuneConfig
from synth.pipeline.config import field_docs
from synth.ppo.config import PPOConfig
from synth.routing.config import RouteConfig
from synth.teacher.browser_config import BrowserTeacherConfig

USERS = (FinetuneConfig, RouteConfig, BrowserTeacherConfig)
PPO_FIELDS = [f.name for f in dataclasses.fields(PPOConfig)]


@pytest.mark.parametrize("cls", USERS, ids=lambda c: c.__name__)
def test_each_stage_config_is_a_ppo_config_checked_as_one(cls):
    assert issubclass(cls, PPOConfig) and set(PPO_FIELDS) <= {f.name for f in dataclasses.fields(cls)}
    with pytest.raises(ConfigError, match="gamma"):
        cls(gamma=1.5)
    with pytest.raises(ConfigError, match="total_timesteps"):
        cls(total_timesteps=-1)
    assert type(cls().ppo_config()) is PPOConfig
    docs = field_docs(cls)  # the base's field docs where the stage config does not write its own
    assert all(docs.get(name) for name in PPO_FIELDS), [n for n in PPO_FIELDS if not docs.get(n)]


def test_the_trainer_gets_the_stage_configs_own_values():
    route = RouteConfig(learning_rate=1e-3).ppo_config()
    assert (route.n_steps, route.batch_size, route.learning_rate, route.imitation_coef) == (256, 32, 1e-3, 0.0)
    assert FinetuneConfig(student="monolithic", n_epochs=2).ppo_config() == PPOConfig(n_epochs=2)
    browser = BrowserTeacherConfig(total_timesteps=0).ppo_config()
    assert (browser.total_timesteps, browser.n_envs, browser.learning_rate) == (0, 2, 1e-4)


def test_settings_a_stage_cannot_honour_are_refused_in_one_line():
    with pytest.raises(ConfigError, match="no teacher"):
        RouteConfig(imitation_coef=0.1)
    with pytest.raises(ConfigError, match="log_every"):
        RouteConfig(log_every=0)
    with pytest.raises(ConfigError, match="browser teacher"):
        BrowserTeacherConfig(env_workers="auto")


def test_curve_rows_come_every_log_every_updates_else_at_each_checkpoint():
    assert (PPOConfig().curve_every, PPOConfig(log_every=1).curve_every) == (10, 1)
    assert (RouteConfig().curve_every, RouteConfig(checkpoint_every=3, log_every=2).curve_every) == (5, 2)
