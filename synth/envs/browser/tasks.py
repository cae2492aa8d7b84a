"""Tasks: the registered tasks, their levels, and :func:`make_task`, which builds any of them.

Every task implements :class:`~synth.envs.browser.task_base.Task` (its setup, evaluation and
reward hooks; a task never touches the browser). Tasks and their difficulty levels (``level=0``
is the easiest, where a learning agent can start):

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
``miniwob``
    A MiniWoB++ page (:mod:`synth.envs.browser.miniwob`).
"""

from __future__ import annotations

import html
from typing import Any, ClassVar

import numpy as np

from synth.envs.browser.miniwob import MiniWoBTask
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
from synth.envs.browser.task_base import CursorStart, Episode, Outcome, Task, page_key
from synth.envs.common import check_choice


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
#: Every task name: :data:`TASKS` and ``miniwob`` (:mod:`synth.envs.browser.miniwob`).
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
