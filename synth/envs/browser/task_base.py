"""The task interface: what an episode asks for, and how its success is read from the event stream.

A task sets an episode up (adds its pages to the generated web, says where the episode starts
and where the cursor begins) and then consumes each step's info dict (the event stream the
instrumentation produced) and the local server's record of form submissions to decide
termination and ``is_success`` (:meth:`Task.evaluate`) and the step's reward terms
(:meth:`Task.reward`: the exploration terms and the task's own), as Minigrid's ``_reward()``
hook does. The env calls the hooks and weighs the terms; a task never touches the browser.

This module holds the base class and the records a task and the env exchange
(:class:`CursorStart`, :class:`Episode`, :class:`Outcome`); the tasks themselves are in
:mod:`synth.envs.browser.tasks` and :mod:`synth.envs.browser.miniwob`, both built on it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar
from urllib.parse import urlsplit

import numpy as np

from synth.envs.browser.server import Submission
from synth.envs.browser.sites import Web
from synth.errors import ConfigError


@dataclass(frozen=True)
class CursorStart:
    """Where the cursor starts: near an element (CSS selector or text) or at a point.

    Attributes:
        selector: CSS selector of the anchor element, or None.
        text: Text to find (its first occurrence) when there is no selector.
        where: ``"center"`` or ``"start"`` (left edge, vertically centred) of the anchor.
        jitter: Uniform offset in ``[-jitter, jitter]`` pixels on each axis.
        point: Fixed ``(x, y)`` when there is no anchor; None for the viewport centre.
        random: Anywhere in the viewport (overrides the rest).
    """

    selector: str | None = None
    text: str | None = None
    where: str = "center"
    jitter: int = 0
    point: tuple[int, int] | None = None
    random: bool = False


@dataclass
class Episode:
    """What a task set up for one episode.

    Attributes:
        start_url: Port-less URL to open.
        cursor: Where the cursor starts.
        goal: Task-specific goal data, shown in ``info["goal"]``.
    """

    start_url: str
    cursor: CursorStart = field(default_factory=CursorStart)
    goal: dict[str, Any] = field(default_factory=dict)
    wait_until: str = "domcontentloaded"
    """Playwright load state the reset waits for (``load`` for a page that starts on onload)."""
    start_script: str | None = None
    """JavaScript function the env evaluates (with ``start_arg``) once the page has loaded."""
    start_arg: Any = None


@dataclass(frozen=True)
class Outcome:
    """A task's verdict on a step."""

    reward: float = 0.0
    terminated: bool = False
    success: bool = False


def page_key(url: str) -> str:
    """A page's identity for novelty: scheme, host and path (no query, fragment or port).

    >>> page_key("http://news.synth.test:8123/p/1?x=2#top")
    'http://news.synth.test/p/1'
    """
    p = urlsplit(url)
    return f"{p.scheme}://{p.hostname or ''}{p.path or '/'}"


class Task:
    """Base class: subclasses set ``name``, ``LEVELS`` and implement ``setup`` and ``evaluate``.

    The exploration reward terms are the same for every task (a goal task weighs them 0 by
    default), so :meth:`reward` lives here; it keeps the episode's bookkeeping (deepest
    scroll per page, sentences already rewarded), which :meth:`begin` resets.

    Args:
        level: Difficulty level, an index into ``LEVELS``.
        min_scroll_px: A scroll earns the ``scroll`` term when it reaches this far past the
            deepest point seen on the page.
        min_selection_chars: A selected sentence earns the ``selection`` term from this many
            characters.

    Raises:
        ConfigError: unknown level.
    """

    name: ClassVar[str] = "task"
    LEVELS: ClassVar[tuple[dict[str, Any], ...]] = ({},)
    #: Whether a cursor nudge with no button held may skip the step's drain (nothing it could
    #: change is read from the page but the hovered link, which the page pushes).
    quiet_moves: ClassVar[bool] = True
    #: JavaScript the env evaluates on the episode's last step, before the drain (or None).
    timeout_script: str | None = None
    #: A folder the env's local web serves under ``local.synth.test`` (or None).
    static_folder = None

    def __init__(self, level: int = 0, *, min_scroll_px: int = 100, min_selection_chars: int = 20):
        if not isinstance(level, (int, np.integer)) or not 0 <= level < len(self.LEVELS):
            raise ConfigError(
                f"task {self.name!r} has levels 0..{len(self.LEVELS) - 1}, got level={level!r}."
            )
        self.level = int(level)
        self.params = dict(self.LEVELS[self.level])
        self.min_scroll_px = int(min_scroll_px)
        self.min_selection_chars = int(min_selection_chars)
        self._deepest: dict[str, int] = {}
        self._rewarded: set[str] = set()

    @property
    def keys(self) -> tuple[str, ...]:
        """The key vocabulary the task needs (fixed for the task and level)."""
        return ()

    @property
    def max_steps(self) -> int:
        """Default episode length."""
        return int(self.params.get("max_steps", 200))

    def setup(self, web: Web, rng: np.random.Generator) -> Episode:
        """Add the task's pages to ``web`` and say how the episode starts."""
        raise NotImplementedError

    def evaluate(self, info: dict[str, Any], submissions: list[Submission]) -> Outcome:
        """Judge the step from its info dict and the server's submissions."""
        raise NotImplementedError

    def resolve_text(self, text: str) -> str:
        """The string a ``type`` action types for a vocabulary entry (the entry itself)."""
        return text

    def page_info(self, state: dict | None) -> dict[str, Any]:
        """Task-specific info keys from the page's state (``window.__synthPageState()``)."""
        return {}

    def begin(self, info: dict[str, Any]) -> None:
        """Start an episode's reward bookkeeping on its first page, which earns nothing.

        Its scroll depth and selection are the baseline the episode's steps are measured
        against (called on every reset, also one that reuses the last episode's web).
        """
        self._deepest = {}
        self._rewarded = set()
        self.reward(info, Outcome())

    def reward(self, info: dict[str, Any], outcome: Outcome) -> dict[str, float]:
        """The step's reward terms, unweighted (the env weighs them with ``reward_weights``).

        ``domain`` and ``page`` are 1 for a web page whose host this env instance never saw
        (``info["novel_domain"]``) and for a page new in the episode (``info["novel_page"]``);
        ``scroll`` is 1 when the page is scrolled ``min_scroll_px`` past its deepest point so
        far; ``selection`` counts the newly selected sentences of ``min_selection_chars`` or
        more that are at least half covered; ``task`` is ``outcome.reward``.

        Args:
            info: The step's info dict (``url``, ``novel_domain``, ``novel_page``, ``scroll``,
                ``selection``, ``selection_cover``).
            outcome: The task's verdict on the step (:meth:`evaluate`).

        Returns:
            ``{"domain", "page", "scroll", "selection", "task"}`` terms.
        """
        url = info["url"]
        on_web = url.startswith("http")
        terms = {
            "domain": 1.0 if on_web and info["novel_domain"] else 0.0,
            "page": 1.0 if info["novel_page"] else 0.0,
            "scroll": 0.0,
            "selection": 0.0,
        }
        key, depth = page_key(url), int(info["scroll"][1])
        if depth >= self._deepest.get(key, 0) + self.min_scroll_px:
            self._deepest[key] = depth
            terms["scroll"] = 1.0
        for sentence, cover in zip(info["selection"], info["selection_cover"]):
            if cover >= 0.5 and len(sentence) >= self.min_selection_chars and sentence not in self._rewarded:
                self._rewarded.add(sentence)
                terms["selection"] += 1.0
        terms["task"] = outcome.reward
        return terms


__all__ = ["CursorStart", "Episode", "Outcome", "Task", "page_key"]
