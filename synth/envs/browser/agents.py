"""Reference agents: a uniformly random one and scripted ones that read the page.

The scripted agents are privileged: they ask the env where elements are
(:meth:`BrowserEnv.element_rect`) instead of looking at pixels, then act only through the
ordinary action space, one action a step. :class:`ScriptedAgent` (BrowserEnv's own tasks) and
:class:`MiniWoBScriptedAgent` (the registered MiniWoB++ pages) show that every task level can
be solved with the declared actions and give the success ceiling the benchmark quotes;
:class:`FormExpert` labels a learner's states for DAgger.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from synth.envs.browser.env import BrowserEnv
from synth.envs.browser.miniwob import MiniWoBTask


class RandomAgent:
    """Uniformly random actions from the env's action space."""

    def __init__(self, env, seed: int | None = None):
        self.space = env.action_space
        self.space.seed(seed)

    def reset(self, info: dict) -> None:
        """Start of an episode (nothing to remember)."""

    def act(self, obs, info: dict):
        """One random action."""
        return self.space.sample()


class ScriptedAgent:
    """Solves ``form``, ``navigate`` and ``select`` episodes with the declared actions.

    Args:
        env: A :class:`BrowserEnv` (or a wrapper of one).
    """

    def __init__(self, env):
        self.env: BrowserEnv = env.unwrapped
        self.codec = self.env.codec
        self.names = self.codec.names()
        self.queue: deque = deque()
        self.plan: deque = deque()

    # ------------------------------------------------------------------ primitives

    def _op(self, name: str, at: tuple[int, int] | None = None):
        i = self.names.index(name)
        if self.codec.mode == "relative":
            return i
        w, h = self.codec.viewport
        cols, rows = self.codec.grid
        x, y = at if at is not None else self.env.cursor
        return np.array([min(int(x * cols / w), cols - 1), min(int(y * rows / h), rows - 1), i])

    def _moves_to(self, x: float, y: float) -> list:
        """Nudges from the current cursor to the nearest reachable point of (x, y)."""
        if self.codec.mode == "absolute":
            return []
        step = self.env.config.cursor_step
        cx, cy = self.env.cursor
        w, h = self.codec.viewport
        x, y = min(max(int(x), 0), w - 1), min(max(int(y), 0), h - 1)
        acts = []
        while abs(x - cx) > step // 2 or abs(y - cy) > step // 2:
            sx = int(np.sign(x - cx)) if abs(x - cx) > step // 2 else 0
            sy = int(np.sign(y - cy)) if abs(y - cy) > step // 2 else 0
            name = {
                (0, -1): "move_up", (1, -1): "move_up_right", (1, 0): "move_right",
                (1, 1): "move_down_right", (0, 1): "move_down", (-1, 1): "move_down_left",
                (-1, 0): "move_left", (-1, -1): "move_up_left",
            }[(sx, sy)]
            acts.append(self.names.index(name))
            cx = min(max(cx + sx * step, 0), w - 1)
            cy = min(max(cy + sy * step, 0), h - 1)
        return acts

    def _centre(self, rect) -> tuple[float, float]:
        x, y, w, h = rect
        return x + w / 2, y + h / 2

    # ------------------------------------------------------------------ planning

    def reset(self, info: dict) -> None:
        """Plan the episode from its goal."""
        self.queue.clear()
        self.plan.clear()
        goal = info.get("goal", {})
        task = self.env.config.task
        if task == "form":
            form = self.env.web.forms[goal["form_id"]]
            for page in form.pages:
                for f in page:
                    if f.kind == "text":
                        self.plan.append(("click", f"#{f.name}"))
                        self.plan.append(("key", f"type:{f.target}"))
                    elif f.kind == "checkbox":
                        self.plan.append(("click", f"#{f.name}"))
                    else:
                        self.plan.append(("click", f"#{f.name} option[value='{f.target}']"))
                self.plan.append(("click", "#submit"))
                self.plan.append(("wait_nav", None))
        elif task == "navigate":
            host = goal["url"].split("/")[2]
            if self.env.config.level == 2:
                self.plan.append(("click", f"a[href='http://{host}/']"))
                self.plan.append(("wait_nav", None))
            self.plan.append(("click_link", goal["title"]))
        elif task == "select":
            self.plan.append(("select", goal["sentence"]))

    def _expand(self, item) -> list:
        kind, arg = item
        env = self.env
        if kind == "key":
            return [self._op(arg)]
        if kind == "wait_nav":
            return []
        if kind in ("click", "click_link"):
            rect = env.element_rect(arg) if kind == "click" else env.element_rect("a", arg)
            if rect is None:
                return []
            acts = self._scroll_into_view(rect)
            if acts:
                self.plan.appendleft(item)  # re-plan once scrolled
                return acts
            x, y = self._centre(rect)
            return self._moves_to(x, y) + [("at", (x, y), "click")]
        if kind == "select":
            rects = env._chromium.page.evaluate(
                "(t) => window.__synth.textRects(t, '#target')", arg
            )
            if not rects:
                return []
            acts = self._scroll_into_view(rects[0], rects[-1])
            if acts:
                self.plan.appendleft(item)
                return acts
            fx, fy, _, fh = rects[0]
            lx, ly, lw, lh = rects[-1]
            start = (fx + 2, fy + fh / 2)
            end = (lx + lw - 1, ly + lh / 2)
            return [("goto", start), ("at", start, "press"), ("goto", end), ("at", end, "release")]
        return []

    def _scroll_into_view(self, rect, last=None) -> list:
        h = self.codec.viewport[1]
        top = rect[1]
        bottom = (last or rect)[1] + (last or rect)[3]
        if bottom > h - 8:
            return [self._op("scroll_down")]
        if top < 0:
            return [self._op("scroll_up")]
        return []

    def act(self, obs, info: dict):
        """Next action of the plan."""
        while not self.queue:
            if not self.plan:
                return self._op("move_up") if self.codec.mode == "relative" else self._op("release")
            self.queue.extend(self._expand(self.plan.popleft()))
        a = self.queue.popleft()
        if isinstance(a, tuple) and a[0] == "goto":
            moves = self._moves_to(*a[1])
            if moves:
                self.queue.extendleft(reversed(moves[1:]))
                return moves[0]
            return self.act(obs, info)
        if isinstance(a, tuple) and a[0] == "at":
            _, at, name = a
            return self._op(name, at)
        return a


class MiniWoBScriptedAgent:
    """Solves the registered MiniWoB++ tasks through the ordinary action space.

    Privileged like :class:`ScriptedAgent`: it asks the page where elements are
    (:meth:`BrowserEnv.element_rect`), then nudges the cursor there and clicks, or types a
    token, one action a step.
    """

    def __init__(self, env):
        self.env = env.unwrapped
        self.task: MiniWoBTask = self.env.task
        self._nav = ScriptedAgent(env)
        self.names = self.env.codec.names()
        self.queue: list = []
        self.plan: list = []

    def reset(self, info: dict) -> None:
        self.queue, self.plan = [], []
        for step in self.task.spec.plan:
            if step[0] == "checkboxes":
                fields = self.task.fields
                self.plan += [("click", "#boxes label", fields[k]) for k in sorted(fields)]
            elif step[0] == "dialog2":
                if self.task.fields.get("target") == "x":
                    self.plan.append(("click", ".ui-dialog-titlebar-close", None))
                else:
                    self.plan.append(("click", ".ui-dialog-buttonpane button", "{target}"))
            else:
                self.plan.append(step)

    def _expand(self, step) -> list:
        if step[0] == "type":
            return [self.names.index(f"type:{step[1]}")]
        _, selector, text = step
        fields = self.task.fields
        selector = selector.format(**fields)
        text = text.format(**fields) if text else None
        rect = self.env.element_rect(selector, text)
        if rect is None:
            raise RuntimeError(f"{self.task.spec.name}: no element {selector!r} {text!r} on the page")
        x, y, w, h = rect
        # Before clicking, look again: the element may have moved meanwhile (an animation).
        return [*self._nav._moves_to(x + w / 2, y + h / 2), ("verify", step)]

    def act(self, obs, info: dict):
        for _ in range(10):
            while not self.queue:
                if not self.plan:
                    return self.names.index("move_up")  # nothing left to do: a harmless nudge
                self.queue = self._expand(self.plan.pop(0))
            item = self.queue.pop(0)
            if not isinstance(item, tuple):
                return item
            step = item[1]
            fields = self.task.fields
            rect = self.env.element_rect(step[1].format(**fields), step[2].format(**fields) if step[2] else None)
            cx, cy = self.env.cursor
            if rect and rect[0] <= cx < rect[0] + rect[2] and rect[1] <= cy < rect[1] + rect[3]:
                return self.names.index("click")
            self.queue = self._expand(step)
        return self.names.index("click")


def run_episode(env, agent, seed: int | None = None, on_step=None) -> dict:
    """Run one episode; returns ``{"success", "return", "steps", "warnings"}``."""
    obs, info = env.reset(seed=seed)
    agent.reset(info)
    total, steps, warnings = 0.0, 0, []
    if on_step is not None:
        on_step(obs, info, None, 0.0)
    while True:
        action = agent.act(obs, info)
        obs, reward, terminated, truncated, info = env.step(action)
        total += reward
        steps += 1
        if info.get("warning"):
            warnings.append(info["warning"])
        if on_step is not None:
            on_step(obs, info, action, reward)
        if terminated or truncated:
            return {"success": bool(info["is_success"]), "return": total, "steps": steps,
                    "warnings": warnings}


_FIELD_STATE_JS = """(names) => names.map((n) => {
  const e = document.getElementById(n);
  if (!e) return null;
  const v = e.type === "checkbox" ? (e.checked ? "on" : "") : String(e.value);
  const end = e.type === "text" && e.selectionStart === v.length && e.selectionEnd === v.length;
  return [v, end];
})"""


class FormExpert:
    """The form task's expert that acts from whatever state an episode is in (DAgger's labeller).

    :class:`ScriptedAgent` plans a whole episode at its reset and replays the plan; a learner's own
    states (a field left unfocused, a wrong token typed, the cursor elsewhere) are off that plan. This
    expert reads the state afresh at every step (privileged: field values, the caret, element
    positions, the focus) and returns the next action of a shortest completion, with the ordinary
    actions: for each field of the page in order, a text field whose value is the target is done; a
    focused one that is empty gets its token typed; a focused one with a wrong value is cleared with
    Backspace (after a click at its right end when the caret is not at the end); any other field is
    clicked (nudges to its centre, then ``click``); with every field right, the submit button is
    clicked. A held mouse button is released first. Off the form's pages it nudges (no-op).

    Args:
        env: A BrowserEnv ``form`` task in ``relative`` action mode (or a wrapper of one).
    """

    def __init__(self, env):
        self.env: BrowserEnv = env.unwrapped
        if self.env.config.task != "form" or self.env.codec.mode != "relative":
            raise ValueError("FormExpert needs a BrowserEnv form task with relative actions.")
        self._moves = ScriptedAgent(env)
        self.names = self._moves.names

    def reset(self, info: dict) -> None:
        """Start of an episode (the expert keeps no plan)."""

    def _click(self, x: float, y: float) -> int:
        moves = self._moves._moves_to(x, y)
        return moves[0] if moves else self.names.index("click")

    def act(self, obs, info: dict) -> int:
        """The expert's action in the current state."""
        env, op = self.env, self.names.index
        if info.get("mouse_held"):
            return op("release")
        goal = info.get("goal") or {}
        form = env.web.forms.get(goal.get("form_id", "")) if env.web is not None else None
        url = info.get("url", "").split("?")[0].rstrip("/")
        page = next((p for p in range(len(form.pages)) if url.endswith(f"/form/{form.form_id}/{p}")), None) \
            if form is not None else None
        if page is None:
            return op("move_up")
        fields = form.pages[page]
        state = env._guarded(lambda: env._chromium.page.evaluate(_FIELD_STATE_JS, [f.name for f in fields]),
                             "expert") or [None] * len(fields)
        focus = info.get("focus") or {}
        focused = focus.get("name", "") if focus.get("tag") in ("input", "select") else ""
        for f, st in zip(fields, state):
            value, caret_at_end = st if st is not None else ("", False)
            if f.kind == "text":
                if value == f.target:
                    continue
                rect = env.element_rect(f"#{f.name}")
                if rect is None:
                    return op("move_up")
                scroll = self._moves._scroll_into_view(rect)
                if scroll:
                    return scroll[0]
                if focused == f.name and value == "":
                    return op(f"type:{f.target}")
                if focused == f.name and caret_at_end:
                    return op("key:Backspace")
                x, y = self._moves._centre(rect)
                if focused == f.name:  # a wrong value, the caret inside it: click at its right end
                    x = rect[0] + rect[2] - 8
                return self._click(x, y)
            if f.kind == "checkbox":
                if value == "on":
                    continue
                selector = f"#{f.name}"
            else:
                if value == f.target:
                    continue
                selector = f"#{f.name} option[value='{f.target}']"
            rect = env.element_rect(selector)
            if rect is None:
                return op("move_up")
            scroll = self._moves._scroll_into_view(rect)
            return scroll[0] if scroll else self._click(*self._moves._centre(rect))
        rect = env.element_rect("#submit")
        if rect is None:
            return op("move_up")
        scroll = self._moves._scroll_into_view(rect)
        return scroll[0] if scroll else self._click(*self._moves._centre(rect))
