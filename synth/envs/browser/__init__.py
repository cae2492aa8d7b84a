"""BrowserEnv: a Gymnasium environment over a real headless Chromium and its own local web.

See :class:`~synth.envs.browser.env.BrowserEnv` and ``docs/BROWSERENV.md``.
"""

from .chromium import ChromiumMissingError
from .config import BrowserEnvConfig
from .env import BrowserCrashError, BrowserEnv
from .tasks import TASKS, make_task

__all__ = [
    "BrowserCrashError",
    "BrowserEnv",
    "BrowserEnvConfig",
    "ChromiumMissingError",
    "TASKS",
    "make_task",
]
