"""Tasks: what an episode asks for, and how its success is read from the event stream.

A task sets an episode up (adds its pages to the generated web, says where the episode starts
and where the cursor begins) and then consumes each step's info dict (the event stream the
instrumentation produced) and the local server's record of form submissions to decide
termination and ``is_success`` (:meth:`Task.evaluate`) and the step's reward terms
(:meth:`Task.reward`: the exploration terms and the task's own), as Minigrid's ``_reward()``
hook does. The env calls the hooks and weighs the terms; a task never touches the browser.

Tasks and their difficulty levels (``level=0`` is the easiest, where a learning agent can
start):

``explore``
    No goal; the exploration reward only. Never terminates.
``form`` (the routing study's task)
    Fill the named fields with the given values and submit; success is checked on the server
    from the submitted data. Levels grow the fields per form, pages per form, distractor
    tokens, and move the cursor start away from the first field.
``navigate``
    Reach a named page: a big link next to the cursor (0), one link in a list (1), a page two
    hops away on another domain (2).
``select``
    Select a given sentence (at least ``min_cover`` of its characters): a short sentence in big
    type under the cursor (0), a sentence in a normal paragraph (1), below the fold (2).
"""

from __future__ import annotations

import html
from dataclasses import dataclass, field
from typing import Any, ClassVar
from urllib.parse import urlsplit

import numpy as np

from synth.envs.browser.server import Submission
from synth.envs.browser.sites import (
    FORM_CHOICES,
    FORM_TOKENS,
    TASK_HOST,
    Form,
    FormField,
    TextGen,
    Web,
    page_html,
)
from synth.envs.common import check_choice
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


class ExploreTask(Task):
    """No goal: start on a domain's home page, explore for the exploration reward."""

    name = "explore"
    LEVELS = ({"max_steps": 200},)

    def setup(self, web: Web, rng: np.random.Generator) -> Episode:
        hosts = [h for h in web.hosts if h != TASK_HOST]
        host = str(rng.choice(hosts))
        return Episode(start_url=f"http://{host}/", cursor=CursorStart())

    def evaluate(self, info, submissions) -> Outcome:
        return Outcome()


class FormTask(Task):
    """Fill a form's named fields with given values and submit it.

    Success is read from the local server's record of the submission: every field of every
    page must have the target value. A submission with a wrong value ends the episode without
    success. Level parameters: ``fields`` (kinds per page), ``tokens`` (size of the token
    vocabulary the text values are drawn from; the rest are distractors), ``autofocus``,
    ``cursor`` (``"field"`` on the first field, ``"near"`` within 48 px of it, ``"random"``).
    With ``hint`` each text field shows its target value as a centred placeholder (the zoomed view
    at the field then sees what to type; without it the value is only in the instruction above).
    """

    name = "form"
    LEVELS = (
        {"fields": (("text",),), "tokens": 1, "autofocus": True, "cursor": "field", "max_steps": 20},
        {"fields": (("text",),), "tokens": 2, "autofocus": False, "cursor": "near", "max_steps": 40},
        {"fields": (("text", "checkbox"),), "tokens": 2, "autofocus": False, "cursor": "random",
         "max_steps": 80},
        {"fields": (("text", "checkbox", "select"),), "tokens": 3, "autofocus": False,
         "cursor": "random", "max_steps": 120},
        {"fields": (("text", "checkbox"), ("select", "text")), "tokens": 4, "autofocus": False,
         "cursor": "random", "max_steps": 200},
    )
    _LABELS: ClassVar[dict[str, tuple[str, ...]]] = {
        "text": ("Name", "City", "Pet", "Friend"),
        "checkbox": ("Subscribe", "Agree"),
        "select": ("Colour", "Size"),
    }

    def __init__(self, level: int = 0, *, hint: bool = False, **options: Any):
        super().__init__(level, **options)
        self.hint = bool(hint)

    @property
    def keys(self) -> tuple[str, ...]:
        return tuple(FORM_TOKENS[: self.params["tokens"]]) + ("Tab", "Enter", "Backspace")

    def setup(self, web: Web, rng: np.random.Generator) -> Episode:
        used = {k: 0 for k in self._LABELS}
        pages = []
        first = True
        for kinds in self.params["fields"]:
            fields = []
            for kind in kinds:
                label = self._LABELS[kind][used[kind]]
                used[kind] += 1
                name = label.lower()
                if kind == "text":
                    target = str(rng.choice(FORM_TOKENS[: self.params["tokens"]]))
                    fld = FormField(name, label, "text", target, autofocus=first and self.params["autofocus"])
                elif kind == "checkbox":
                    fld = FormField(name, label, "checkbox", "on")
                else:
                    opts = FORM_CHOICES[:4]
                    fld = FormField(name, label, "select", str(rng.choice(opts)), opts)
                first = False
                fields.append(fld)
            pages.append(tuple(fields))
        form = Form(f"task{int(rng.integers(1_000_000))}", "Form", tuple(pages), hint=self.hint)
        web.add_form(form)
        first_field = f"#{form.pages[0][0].name}"
        mode = self.params["cursor"]
        cursor = {
            "field": CursorStart(selector=first_field),
            "near": CursorStart(selector=first_field, jitter=48),
            "random": CursorStart(random=True),
        }[mode]
        goal = {"form_id": form.form_id, "values": {f.name: f.target for f in form.fields}}
        self._form = form
        return Episode(start_url=form.url(0), cursor=cursor, goal=goal)

    def evaluate(self, info, submissions) -> Outcome:
        form = self._form
        mine = [s for s in submissions if s.form_id == form.form_id]
        if not mine:
            return Outcome()
        ok = all(mine[-1].values.get(f.name, "") == f.target for f in form.fields)
        return Outcome(reward=1.0 if ok else 0.0, terminated=True, success=ok)


class NavigateTask(Task):
    """Reach a named page of the generated web."""

    name = "navigate"
    LEVELS = (
        {"kind": "big_link", "max_steps": 20},
        {"kind": "list", "max_steps": 60},
        {"kind": "two_hops", "max_steps": 120},
    )

    def setup(self, web: Web, rng: np.random.Generator) -> Episode:
        pages = sorted(k for k in web.pages if k[1].startswith("/p/"))
        host, path = pages[int(rng.integers(len(pages)))]
        title = web.titles[(host, path)]
        target = f"http://{host}{path}"
        kind = self.params["kind"]
        head = f"<div class='task'>Open the page “{html.escape(title)}”.</div>"
        if kind == "big_link":
            body = head + f"<p class='big'><a id='target' href='{target}'>{html.escape(title)}</a></p>"
            cursor = CursorStart(selector="#target", jitter=12)
        elif kind == "list":
            others = [pages[int(i)] for i in rng.permutation(len(pages))[:7] if pages[int(i)] != (host, path)][:6]
            items = [(host, path)] + others
            order = rng.permutation(len(items))
            links = "".join(
                f"<li><a href='http://{items[i][0]}{items[i][1]}'>{html.escape(web.titles[items[i]])}</a></li>"
                for i in order
            )
            body = head + f"<ul>{links}</ul>"
            cursor = CursorStart(random=True)
        else:
            domains = sorted({h for h, _ in pages})
            links = "".join(f"<li><a href='http://{d}/'>{d.split('.')[0]} home</a></li>" for d in domains)
            body = head + f"<p>It is listed on its site's home page.</p><ul>{links}</ul>"
            cursor = CursorStart(random=True)
        url = web.add_page(TASK_HOST, "/task/navigate", "Navigate", body)
        self._target = target
        return Episode(start_url=url, cursor=cursor, goal={"url": target, "title": title})

    def evaluate(self, info, submissions) -> Outcome:
        url = info["url"].split("#")[0].split("?")[0]
        if url == self._target:
            return Outcome(reward=1.0, terminated=True, success=True)
        return Outcome()


class SelectTask(Task):
    """Select a given sentence; success once ``min_cover`` of its characters are selected."""

    name = "select"
    LEVELS = (
        {"kind": "big", "min_cover": 0.8, "max_steps": 40},
        {"kind": "paragraph", "min_cover": 0.8, "max_steps": 100},
        {"kind": "below_fold", "min_cover": 0.8, "max_steps": 150},
    )

    def setup(self, web: Web, rng: np.random.Generator) -> Episode:
        gen = TextGen(rng)
        kind = self.params["kind"]
        if kind == "big":
            # A short sentence: 6 words in 28 px type.
            target = f"The {gen.word()} {gen.rng.choice(['finds', 'holds', 'keeps'])} the {gen.word()}."
        else:
            target = gen.sentence()
        before = gen.paragraph(int(rng.integers(1, 3)))
        after = gen.paragraph(int(rng.integers(1, 3)))
        head = f"<div class='task'>Select the sentence: “{html.escape(target)}”</div>"
        if kind == "big":
            body = head + f"<p class='big' id='target'>{html.escape(target)}</p>"
            cursor = CursorStart(selector="#target", where="start", jitter=0)
        else:
            filler = ""
            if kind == "below_fold":
                filler = "".join(f"<p>{html.escape(' '.join(gen.paragraph(5)))}</p>" for _ in range(6))
            text = html.escape(" ".join(before + [target] + after))
            body = head + filler + f"<p id='target'>{text}</p>"
            cursor = CursorStart(random=True)
        url = web.add_page(TASK_HOST, "/task/select", "Select", body)
        self._target = target
        return Episode(start_url=url, cursor=cursor, goal={"sentence": target})

    def evaluate(self, info, submissions) -> Outcome:
        for text, cover in zip(info["selection"], info["selection_cover"]):
            if text == self._target and cover >= self.params["min_cover"]:
                return Outcome(reward=1.0, terminated=True, success=True)
        return Outcome()


TASKS: dict[str, type[Task]] = {
    t.name: t for t in (ExploreTask, FormTask, NavigateTask, SelectTask)
}
#: Every task name: :data:`TASKS` and ``miniwob`` (:mod:`synth.envs.browser.miniwob`, which
#: builds on this module).
TASK_NAMES: tuple[str, ...] = (*TASKS, "miniwob")


def make_task(name: str, level: int = 0, **options: Any) -> Task:
    """Instantiate a task by name.

    Args:
        name: One of :data:`TASK_NAMES`.
        level: Difficulty level.
        **options: Reward thresholds (``min_scroll_px``, ``min_selection_chars``); for
            ``miniwob`` also ``miniwob_task``, ``clock`` and ``reward``.

    Raises:
        ConfigError: unknown name (with the closest valid one) or level.
    """
    check_choice("task", name, TASK_NAMES)
    if name == "miniwob":
        from synth.envs.browser.miniwob import MiniWoBTask

        return MiniWoBTask(level, **options)
    options = {k: v for k, v in options.items() if not k.startswith("miniwob_") and k not in ("clock", "reward")}
    return TASKS[name](level, **options)


__all__ = [
    "CursorStart",
    "Episode",
    "ExploreTask",
    "FormTask",
    "NavigateTask",
    "Outcome",
    "SelectTask",
    "TASKS",
    "TASK_NAMES",
    "Task",
    "make_task",
    "page_html",
    "page_key",
]
