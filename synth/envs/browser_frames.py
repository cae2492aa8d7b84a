"""BrowserEnv as Section 5.7 preprocesses it (Table 5.7): zoomed 96x96 RGB in [0, 1], 1 frame, relative primitives.

The chapter's pixel networks (:class:`~synth.nets.policy.NatureEncoder`) take channel-first float
frames in [0, 1]; BrowserEnv gives ``(96, 96, 3)`` uint8 crops. :class:`ChannelFirstFrames` converts
them and leaves actions, rewards and ``info`` untouched (``env.unwrapped`` is the BrowserEnv, so the
labels of the routing and synthesis studies are read from its ``info``).

## Registered Configurations

* ``synth/BrowserEnv-Form-L{0..4}-Frames-v0``: the form task at levels 0 to 4, zoomed 96 x 96,
  ``Box(0, 1, (3, 96, 96), float32)``, relative actions.
* ``synth/BrowserEnv-Form-L{0..4}-Hint-Frames-v0``: the same with ``form_hint=True``: each text field
  shows its target value as a centred placeholder, so the fovea sees what to type once the cursor is
  at the field (without it the value is only in the instruction, outside the 96 x 96 crop).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

FORM_LEVELS = 5


class ChannelFirstFrames(gym.ObservationWrapper):
    """``(H, W, C)`` uint8 frames to ``(C, H, W)`` float32 in [0, 1]."""

    def __init__(self, env: gym.Env):
        super().__init__(env)
        h, w, c = env.observation_space.shape
        self.observation_space = spaces.Box(0.0, 1.0, (c, h, w), np.float32)

    def observation(self, observation):
        return np.ascontiguousarray(np.asarray(observation).transpose(2, 0, 1), dtype=np.float32) / np.float32(255)


def make_form_frames(level: int = 0, **kwargs) -> gym.Env:
    """A zoomed BrowserEnv form task of ``level`` with channel-first [0, 1] frames."""
    from synth.envs.browser.env import BrowserEnv

    kwargs = {"task": "form", "level": level, "observation_mode": "zoomed", "action_mode": "relative", **kwargs}
    return ChannelFirstFrames(BrowserEnv(**kwargs))


def register_browser_frames_envs() -> list[str]:
    """Register ``synth/BrowserEnv-Form-L{level}[-Hint]-Frames-v0`` (idempotent); returns the ids."""
    ids = []
    for level in range(FORM_LEVELS):
        for suffix, extra in (("", {}), ("-Hint", {"form_hint": True})):
            env_id = f"synth/BrowserEnv-Form-L{level}{suffix}-Frames-v0"
            if env_id not in gym.registry:
                gym.register(id=env_id, entry_point="synth.envs.browser_frames:make_form_frames",
                             kwargs={"level": level, **extra}, nondeterministic=True)
            ids.append(env_id)
    return ids


#: State types of a form episode read from ``info`` (the chapter's labelled states, Section 5.7).
STATE_LABELS = ("text_focus", "over_submit", "page2")


def form_state_labels(base, info: dict) -> dict:
    """Labels of the state a BrowserEnv form episode is in, from its ``info`` (and the submit button's
    rectangle, asked of the page: the one privileged read, for analysis only, never for the policy).

    * ``text_focus``: the focused element is one of the form's text fields;
    * ``over_submit``: the cursor is over the submit button;
    * ``page2``: the page is the second page of a two-page form (page index 1);
    * ``page``: the form page index (-1 off the form), ``cursor_over``: ``submit``, ``field`` (a text,
      checkbox or select field), or ``none``; ``focus``: the focused field's kind or ``none``.
    """
    goal = info.get("goal") or {}
    form = base.web.forms.get(goal.get("form_id")) if goal.get("form_id") else None
    kinds = {f.name: f.kind for f in form.fields} if form is not None else {}
    focus = info.get("focus") or {}
    focus_kind = kinds.get(focus.get("name", ""), "none") if focus.get("tag") in ("input", "select") else "none"
    page = -1
    if form is not None:
        for p in range(len(form.pages)):
            if info.get("url", "").split("?")[0].rstrip("/").endswith(f"/form/{form.form_id}/{p}"):
                page = p
    x, y = info.get("cursor", base.cursor)

    def inside(rect) -> bool:
        return bool(rect) and rect[0] <= x <= rect[0] + rect[2] and rect[1] <= y <= rect[1] + rect[3]

    over = "none"
    if page >= 0 and inside(base.element_rect("#submit")):
        over = "submit"
    elif page >= 0 and any(inside(base.element_rect(f"#{name}")) for name in kinds):
        over = "field"
    return {"text_focus": focus_kind == "text", "over_submit": over == "submit",
            "page2": page == 1 and form is not None and len(form.pages) == 2,
            "page": page, "cursor_over": over, "focus": focus_kind}


class LabelledStates(gym.Wrapper):
    """Records :func:`form_state_labels` of every state (the reset's and each step's) and each step's
    action name; ``states`` and ``actions`` are cleared at every reset."""

    def __init__(self, env: gym.Env):
        super().__init__(env)
        self.states: list[dict] = []
        self.actions: list[str] = []

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self.states, self.actions = [form_state_labels(self.env.unwrapped, info)], []
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.actions.append(info.get("action_name", ""))
        self.states.append(form_state_labels(self.env.unwrapped, info))
        return obs, reward, terminated, truncated, info
