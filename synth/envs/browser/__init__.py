"""BrowserEnv: a Gymnasium environment over a real headless Chromium and its own local web.

See :class:`~synth.envs.browser.env.BrowserEnv` and ``docs/BROWSERENV.md``.
"""

from synth.envs.browser.chromium import ChromiumMissingError
from synth.envs.browser.config import BrowserEnvConfig
from synth.envs.browser.env import BrowserCrashError, BrowserEnv
from synth.envs.browser.tasks import TASKS, make_task

__all__ = [
    "BrowserCrashError",
    "BrowserEnv",
    "BrowserEnvConfig",
    "ChromiumMissingError",
    "TASKS",
    "make_task",
]
