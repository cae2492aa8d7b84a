"""Configuration of a BrowserEnv instance: one frozen dataclass, a docstring per field."""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any, Literal

from synth.envs.browser.chromium import DEFAULT_EXECUTABLE
from synth.envs.browser.miniwob import MINIWOB_CLOCKS, MINIWOB_REWARDS, MINIWOB_TASKS
from synth.envs.browser.sites import DOMAIN_NAMES
from synth.envs.browser.tasks import TASK_NAMES
from synth.envs.common import ACTION_MODES, OBSERVATION_MODES, check_choice
from synth.errors import ConfigError, did_you_mean

#: Reward terms and their default weights for the exploration task.
EXPLORE_WEIGHTS: dict[str, float] = {
    "domain": 1.0,
    "page": 0.2,
    "scroll": 0.02,
    "selection": 0.1,
    "task": 0.0,
}
#: Default weights for goal tasks: the task's reward only.
TASK_WEIGHTS: dict[str, float] = {
    "domain": 0.0,
    "page": 0.0,
    "scroll": 0.0,
    "selection": 0.0,
    "task": 1.0,
}


@dataclass(frozen=True)
class BrowserEnvConfig:
    """Everything a BrowserEnv instance is built from (the kwargs of ``gymnasium.make``)."""

    task: str = "explore"
    """``explore``, ``form``, ``navigate``, ``select`` (see :mod:`synth.envs.browser.tasks`) or
    ``miniwob`` (:mod:`synth.envs.browser.miniwob`)."""
    miniwob_task: str = "click-test"
    """The MiniWoB++ page when ``task="miniwob"`` (a key of ``MINIWOB_TASKS``)."""
    miniwob_clock: Literal["steps", "wall"] = "steps"
    """MiniWoB++ episode clock: ``steps`` (``max_steps`` is the time limit) or the page's ``wall``
    clock (10 s)."""
    miniwob_reward: Literal["page", "raw", "binary"] = "page"
    """MiniWoB++ reward: the ``page``'s (time-scaled), its ``raw`` reward, or ``binary`` (+1/-1)."""
    utterance_in_obs: bool = False
    """Add the page's instruction to the observation (a ``Dict`` with a ``Text`` ``utterance``);
    MiniWoB++ tasks only."""
    level: int = 0
    """Difficulty level of the task (0 is the easiest)."""
    form_hint: bool = False
    """``form`` task only: each text field shows its target value as a centred placeholder (visible
    in a zoomed view at the field; without it the value is only in the instruction)."""
    observation_mode: Literal["full", "zoomed", "both"] = "full"
    """``full`` frame, ``zoomed`` crop around the cursor, or ``both`` (a ``Dict``)."""
    action_mode: Literal["relative", "absolute"] = "relative"
    """``relative`` nudges (``Discrete``) or ``absolute`` pointing (``MultiDiscrete``)."""
    viewport: tuple[int, int] = (640, 480)
    """Browser viewport ``(width, height)`` in pixels."""
    full_size: tuple[int, int] = (160, 120)
    """``(width, height)`` the full frame is resized to."""
    fovea_size: tuple[int, int] = (96, 96)
    """``(width, height)`` of the zoomed crop (96 x 96 in the routing study)."""
    cursor_step: int = 16
    """Pixels one nudge moves the cursor."""
    scroll_step: int = 120
    """Pixels one wheel action scrolls."""
    keys: tuple[str, ...] | None = None
    """Key vocabulary (characters, tokens, ``Tab``, ``Enter``, ``Backspace``, ...);
    None takes the task's."""
    absolute_grid: tuple[int, int] | None = None
    """``(columns, rows)`` of the absolute pointing grid; None is one cell a pixel."""
    max_steps: int | None = None
    """Steps before ``truncated``; None takes the task's default."""
    reward_weights: dict[str, float] = field(default_factory=dict)
    """Overrides of the reward weights (``domain``, ``page``, ``scroll``, ``selection``,
    ``task``)."""
    min_scroll_px: int = 100
    """A scroll counts as meaningful when it reaches this far past the deepest point seen on
    the page."""
    min_selection_chars: int = 20
    """A selected sentence counts as non-trivial from this many characters."""
    start_url: str | None = None
    """Start here instead of the task's page: a URL of the local web, or a local HTML file or
    folder, served under ``local.synth.test``."""
    n_domains: int = 4
    """Domains in the generated web."""
    pages_per_domain: int = 6
    """Pages under each domain's home page."""
    site_seed: int | None = None
    """Fix the generated web across episodes; None draws it from the reset seed."""
    screenshot_format: Literal["jpeg", "png"] = "jpeg"
    """Capture format (JPEG decodes faster; PNG is lossless)."""
    jpeg_quality: int = 90
    """JPEG quality, 1..100."""
    zoomed_clip: bool = False
    """In ``zoomed`` mode, capture only the fovea's clip instead of the whole viewport (the
    same pixels in PNG; ``bench/bench_browser.py ab`` measures both)."""
    step_timeout_s: float = 10.0
    """A step (or reset) that takes longer kills and restarts the browser."""
    stale_after_s: float = 60.0
    """After this long without hearing from the browser, probe it before the next step."""
    nav_timeout_s: float = 5.0
    """Longest wait for a page to load after a click, key or reset."""
    launch_timeout_s: float = 30.0
    """Longest wait for Chromium to start."""
    chromium_path: str = DEFAULT_EXECUTABLE
    """The Chromium binary (Debian's ``/usr/bin/chromium``)."""
    render_mode: str | None = None
    """``rgb_array`` or None."""

    def __post_init__(self):
        check_choice("task", self.task, TASK_NAMES)
        check_choice("observation_mode", self.observation_mode, OBSERVATION_MODES)
        check_choice("action_mode", self.action_mode, ACTION_MODES)
        if self.render_mode is not None:
            check_choice("render_mode", self.render_mode, ("rgb_array",))
        check_choice("screenshot_format", self.screenshot_format, ("jpeg", "png"))
        if self.task == "miniwob":
            check_choice("miniwob_task", self.miniwob_task, tuple(MINIWOB_TASKS))
            check_choice("miniwob_clock", self.miniwob_clock, MINIWOB_CLOCKS)
            check_choice("miniwob_reward", self.miniwob_reward, MINIWOB_REWARDS)
        elif self.utterance_in_obs:
            raise ConfigError("utterance_in_obs needs task='miniwob' (only MiniWoB++ pages have an utterance).")
        if self.form_hint and self.task != "form":
            raise ConfigError(f"form_hint needs task='form', got task={self.task!r}.")
        for name in ("viewport", "full_size", "fovea_size"):
            v = getattr(self, name)
            if len(v) != 2 or any(int(x) < 8 for x in v):
                raise ConfigError(f"{name} must be (width, height), each >= 8, got {v!r}.")
        for name in ("cursor_step", "scroll_step", "n_domains", "pages_per_domain"):
            if int(getattr(self, name)) < 1:
                raise ConfigError(f"{name} must be >= 1, got {getattr(self, name)!r}.")
        if self.n_domains > len(DOMAIN_NAMES):  # else the web generator refuses it at make()
            raise ConfigError(f"n_domains must be in 1..{len(DOMAIN_NAMES)}, got {self.n_domains}.")
        if self.max_steps is not None and self.max_steps < 1:
            raise ConfigError(f"max_steps must be positive, got {self.max_steps}.")
        if not 1 <= self.jpeg_quality <= 100:
            raise ConfigError(f"jpeg_quality must be in 1..100, got {self.jpeg_quality}.")
        for name in ("step_timeout_s", "nav_timeout_s", "launch_timeout_s", "stale_after_s"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"{name} must be positive, got {getattr(self, name)!r}.")
        for k in self.reward_weights:
            if k not in EXPLORE_WEIGHTS:
                raise ConfigError(
                    f"unknown reward weight {k!r}; expected some of {list(EXPLORE_WEIGHTS)}."
                    + did_you_mean(k, EXPLORE_WEIGHTS)
                )

    @classmethod
    def from_kwargs(cls, **kwargs: Any) -> BrowserEnvConfig:
        """Build from keyword arguments, naming the closest field for a misspelt one.

        Raises:
            ConfigError: unknown keyword or invalid value.

        >>> BrowserEnvConfig.from_kwargs(observation_mod="zoomed")
        Traceback (most recent call last):
        ...
        synth.errors.ConfigError: BrowserEnv got an unknown argument 'observation_mod'. Did you mean: `observation_mode`?
        """
        names = [f.name for f in fields(cls)]
        for k in kwargs:
            if k not in names:
                hint = did_you_mean(k, names) or f" Valid: {names}."
                raise ConfigError(f"BrowserEnv got an unknown argument {k!r}.{hint}")
        for k in ("viewport", "full_size", "fovea_size", "absolute_grid", "keys"):
            if kwargs.get(k) is not None:
                kwargs[k] = tuple(kwargs[k])
        if "reward_weights" in kwargs:
            kwargs["reward_weights"] = dict(kwargs["reward_weights"] or {})
        return cls(**kwargs)

    def weights(self) -> dict[str, float]:
        """The effective reward weights: task defaults updated with :attr:`reward_weights`."""
        base = EXPLORE_WEIGHTS if self.task == "explore" else TASK_WEIGHTS
        return {**base, **{k: float(v) for k, v in self.reward_weights.items()}}
