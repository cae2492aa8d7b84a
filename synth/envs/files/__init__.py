"""FilesEnv: a Gymnasium environment over a real desktop file manager on Xvfb.

See :class:`~synth.envs.files.env.FilesEnv` and ``docs/FILESENV.md``.
"""

from .config import FilesEnvConfig
from .env import FilesEnv
from .manager import FileManagerError
from .tasks import FILE_KEYS, TASKS, Transition, View, make_task
from .xserver import SystemPackageMissingError

__all__ = [
    "FILE_KEYS",
    "FileManagerError",
    "FilesEnv",
    "FilesEnvConfig",
    "SystemPackageMissingError",
    "TASKS",
    "Transition",
    "View",
    "make_task",
]
