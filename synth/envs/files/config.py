"""Configuration of a FilesEnv instance: one frozen dataclass, a docstring per field."""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any, Literal

from synth.envs.common import ACTION_MODES, OBSERVATION_MODES
from synth.envs.files.tasks import TASKS, RewardHook
from synth.errors import ConfigError, did_you_mean


def _choice(kind: str, value: Any, choices) -> None:
    if value not in choices:
        raise ConfigError(f"unknown {kind} {value!r}; expected one of {list(choices)}."
                          + did_you_mean(str(value), choices))


@dataclass(frozen=True)
class FilesEnvConfig:
    """Everything a FilesEnv instance is built from (the kwargs of ``gymnasium.make``)."""

    task: str = "open"
    """``open``, ``select``, ``copy``, ``move``, ``rename``, ``delete``, ``mkdir`` or ``find``
    (see :mod:`.tasks`)."""
    level: int = 0
    """Difficulty level of the task (0: the target is under the cursor)."""
    observation_mode: Literal["full", "zoomed", "both"] = "full"
    """``full`` frame, ``zoomed`` crop around the cursor, or ``both`` (a ``Dict``)."""
    action_mode: Literal["relative", "absolute"] = "relative"
    """``relative`` nudges (``Discrete``) or ``absolute`` pointing (``MultiDiscrete``)."""
    screen: tuple[int, int] = (640, 480)
    """``(width, height)`` of the instance's X screen; the file manager fills it."""
    full_size: tuple[int, int] = (160, 120)
    """``(width, height)`` the full frame is resized to."""
    fovea_size: tuple[int, int] = (96, 96)
    """``(width, height)`` of the zoomed crop."""
    cursor_step: int = 16
    """Pixels one nudge moves the cursor (a folder-view row is 28 px high)."""
    scroll_step: int = 1
    """Wheel clicks one scroll action turns."""
    keys: tuple[str, ...] | None = None
    """Key vocabulary (``Enter``, ``F2``, ``ctrl+c``, tokens typed whole, ...); None takes
    :data:`~.tasks.FILE_KEYS`, the same for every task."""
    absolute_grid: tuple[int, int] | None = None
    """``(columns, rows)`` of the absolute pointing grid; None is one cell a pixel."""
    max_steps: int | None = None
    """Steps before ``truncated``; None takes the task level's default."""
    shaping: RewardHook | None = None
    """``Transition -> float`` added to the task's reward every step (old and new tree, old
    and new view, goal); None: the task's reward alone (1 on success)."""
    settle_quiet_ms: float = 12.0
    """A step ends once the screen has not changed for this long..."""
    settle_max_ms: float = 400.0
    """...or after this long, whichever comes first."""
    step_timeout_s: float = 5.0
    """The file manager answering slower than this counts as hung: it is restarted."""
    launch_timeout_s: float = 20.0
    """Longest wait for the X server and the file manager to start."""
    render_mode: str | None = None
    """``rgb_array`` or None."""

    def __post_init__(self):
        _choice("task", self.task, tuple(TASKS))
        _choice("observation_mode", self.observation_mode, OBSERVATION_MODES)
        _choice("action_mode", self.action_mode, ACTION_MODES)
        if self.render_mode is not None:
            _choice("render_mode", self.render_mode, ("rgb_array",))
        for name in ("screen", "full_size", "fovea_size"):
            v = getattr(self, name)
            if len(v) != 2 or any(int(x) < 8 for x in v):
                raise ConfigError(f"{name} must be (width, height), each >= 8, got {v!r}.")
        if self.screen[0] < 320 or self.screen[1] < 240:
            raise ConfigError(f"screen must be at least (320, 240), got {self.screen!r}.")
        for name in ("cursor_step", "scroll_step"):
            if int(getattr(self, name)) < 1:
                raise ConfigError(f"{name} must be >= 1, got {getattr(self, name)!r}.")
        if self.max_steps is not None and self.max_steps < 1:
            raise ConfigError(f"max_steps must be positive, got {self.max_steps}.")
        for name in ("settle_quiet_ms", "settle_max_ms", "step_timeout_s", "launch_timeout_s"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"{name} must be positive, got {getattr(self, name)!r}.")
        if self.shaping is not None and not callable(self.shaping):
            raise ConfigError(f"shaping must be a callable Transition -> float, got "
                              f"{type(self.shaping).__name__}.")

    @classmethod
    def from_kwargs(cls, **kwargs: Any) -> FilesEnvConfig:
        """Build from keyword arguments, naming the closest field for a misspelt one.

        Raises:
            ConfigError: unknown keyword or invalid value.

        >>> FilesEnvConfig.from_kwargs(observation_mod="zoomed")
        Traceback (most recent call last):
        ...
        synth.errors.ConfigError: FilesEnv got an unknown argument 'observation_mod'. Did you mean: `observation_mode`?
        """
        names = [f.name for f in fields(cls)]
        for k in kwargs:
            if k not in names:
                hint = did_you_mean(k, names) or f" Valid: {names}."
                raise ConfigError(f"FilesEnv got an unknown argument {k!r}.{hint}")
        for k in ("screen", "full_size", "fovea_size", "absolute_grid", "keys"):
            if kwargs.get(k) is not None:
                kwargs[k] = tuple(kwargs[k])
        return cls(**kwargs)
