"""FilesEnv: a Gymnasium environment over a real desktop file manager on Xvfb.

See :class:`~synth.envs.files.env.FilesEnv` and ``docs/FILESENV.md``.
"""

from synth.envs.files.config import FilesEnvConfig
from synth.envs.files.env import FilesEnv
from synth.envs.files.manager import FileManagerError
from synth.envs.files.tasks import FILE_KEYS, TASKS, Transition, View, make_task
from synth.envs.files.xserver import SystemPackageMissingError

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
