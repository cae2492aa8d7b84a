"""MiniWoB++ tasks on BrowserEnv: the ``miniwob`` package's own pages, reward and instruction.

The ``miniwob`` wheel (Farama's MiniWoB++, in the ``synth[browser]`` extra) ships its task
pages (``html/miniwob/<task>.html`` and the ``core``/``common`` scripts they load). BrowserEnv
serves that folder from its local web (``http://local.synth.test/miniwob/<task>.html``; the
pages load nothing from elsewhere), and drives each page the way miniwob's own gymnasium env
does: after the page has loaded, it seeds the page's generator (``Math.seedrandom``) from the
env's reset seed, starts the episode (``core.startEpisodeReal()``), reads the instruction
(``core.getUtterance()``) and, every step, the page's reward globals (``WOB_DONE_GLOBAL``,
``WOB_REWARD_GLOBAL``, ``WOB_RAW_REWARD_GLOBAL``, ``WOB_REWARD_REASON``). The page decides
success and reward; nothing here re-implements a task.

Time. A MiniWoB page gives an episode 10 s of wall clock (some 15 s) and scales a success by
the time left. Wall-clock time makes an episode depend on the machine's load, so by default
(``miniwob_clock="steps"``) the clock is the step count: the page's own timer is pushed out of
reach, the episode is cut at ``max_steps`` by the page's own timeout (``core.endEpisode(-1,
false, "timed out")``, reported as ``truncated``), and a time-scaled success earns
``raw * (1 - steps / max_steps)``, the page's formula with steps for milliseconds.
``miniwob_clock="wall"`` keeps the page's timer and its own reward.

Only the tasks of :data:`MINIWOB_TASKS` are registered: they are solvable with pixels, a
cursor and typing primitives (tokens ``<target>``, ``<username>``, ``<password>`` in the key
vocabulary type the value the instruction names, as miniwob's own ``TYPE_FIELD`` action does).
"""

from __future__ import annotations

import importlib.util
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from synth.envs.browser.server import Submission
from synth.envs.browser.sites import LOCAL_HOST, Web
from synth.envs.browser.task_base import CursorStart, Episode, Outcome, Task
from synth.envs.common import check_choice
from synth.errors import SynthError


class MiniWoBMissingError(SynthError, ImportError):
    """The ``miniwob`` package (whose pages the MiniWoB++ tasks serve) is not installed."""


@dataclass(frozen=True)
class MiniWoBSpec:
    """One registered MiniWoB++ task.

    Attributes:
        name: The page (``html/miniwob/<name>.html``).
        family: ``click``, ``choose`` (tick / pick then submit), ``focus``, ``type`` or
            ``widget`` (jQuery UI: dialogs, tabs, accordions), for the tests and the docs.
        utterance: Regex of the instruction; its named groups are the fields.
        keys: Key vocabulary (typing tokens); empty for pointer-only tasks.
        max_steps: Episode length in steps (the clock under ``miniwob_clock="steps"``).
        plan: The scripted agent's solution: ``("click", selector, text)`` (text may name a
            field as ``{field}``) or ``("type", token)`` steps.
    """

    name: str
    family: str
    utterance: str
    keys: tuple[str, ...] = ()
    max_steps: int = 40
    plan: tuple[tuple, ...] = ()


_SPECS = (
    MiniWoBSpec("click-test", "click", r"Click the button\.", plan=(("click", "#subbtn", None),)),
    MiniWoBSpec("click-test-2", "click", r"Click button (?P<target>.*)\.",
                plan=(("click", "#area button", "{target}"),)),
    MiniWoBSpec("click-button", "click", r'Click on the "(?P<target>.*)" button\.',
                plan=(("click", "#area button", "{target}"),)),
    MiniWoBSpec("click-link", "click", r'Click on the link "(?P<target>.*)"\.',
                plan=(("click", "#area span.alink", "{target}"),)),
    MiniWoBSpec("click-button-sequence", "click", r"Click button ONE, then click button TWO\.",
                max_steps=60, plan=(("click", "#subbtn", None), ("click", "#subbtn2", None))),
    MiniWoBSpec("click-dialog", "widget", r'Close the dialog box by clicking the "x"\.',
                plan=(("click", ".ui-dialog-titlebar-close", None),)),
    MiniWoBSpec("click-dialog-2", "widget",
                r'Click the button in the dialog box labeled "(?P<target>.*)"\.',
                plan=(("dialog2",),)),
    MiniWoBSpec("click-tab", "widget", r"Click on Tab #(?P<target>.*)\.",
                plan=(("click", "#area ul a", "Tab #{target}"),)),
    MiniWoBSpec("click-collapsible", "widget", r"Expand the section below and click submit\.",
                max_steps=60, plan=(("click", "#area h3", None), ("click", "#subbtn", None))),
    MiniWoBSpec("click-checkboxes", "choose", r"Select (?P<targets>.*) and click Submit\.",
                max_steps=80, plan=(("checkboxes",), ("click", "#subbtn", None))),
    MiniWoBSpec("click-option", "choose", r"Select (?P<target>.*) and click Submit\.",
                max_steps=60, plan=(("click", "#boxes label", "{target}"), ("click", "#subbtn", None))),
    MiniWoBSpec("click-widget", "choose", r'Click on a "(?P<target>.*)" widget\.',
                plan=(("click", '#area [data-type="{target}"]', None),)),
    MiniWoBSpec("focus-text", "focus", r"Focus into the textbox\.", plan=(("click", "#tt", None),)),
    MiniWoBSpec("focus-text-2", "focus", r"Focus into the (?P<target>\d)\S* input textbox\.",
                plan=(("click", "#tt{target}", None),)),
    MiniWoBSpec("enter-text", "type",
                r'Enter "(?P<target>.*)" into the text field and press Submit\.',
                keys=("<target>",), max_steps=60,
                plan=(("click", "#tt", None), ("type", "<target>"), ("click", "#subbtn", None))),
    MiniWoBSpec("enter-password", "type",
                r'Enter the password "(?P<target>.*)" into both text fields and press submit\.',
                keys=("<target>",), max_steps=80,
                plan=(("click", "#password", None), ("type", "<target>"), ("click", "#verify", None),
                      ("type", "<target>"), ("click", "#subbtn", None))),
    MiniWoBSpec("login-user", "type",
                r'Enter the username "(?P<username>.*)" and the password "(?P<password>.*)" '
                r"into the text fields and press login\.",
                keys=("<username>", "<password>"), max_steps=80,
                plan=(("click", "#username", None), ("type", "<username>"), ("click", "#password", None),
                      ("type", "<password>"), ("click", "#subbtn", None))),
)

#: The registered MiniWoB++ tasks (``BrowserEnv-MiniWoB-<name>-v0``), by page name.
MINIWOB_TASKS: dict[str, MiniWoBSpec] = {s.name: s for s in _SPECS}

#: Viewport of a MiniWoB++ page: its task area (``#wrap``, 160 x 210 CSS px) and nothing else.
MINIWOB_VIEWPORT = (160, 210)

MINIWOB_CLOCKS = ("steps", "wall")
MINIWOB_REWARDS = ("page", "raw", "binary")

#: The page's own timer is set this far out under the step clock (setTimeout's limit is 2**31-1 ms).
_FAR_MS = 2_000_000_000

# Run once per episode after the page has loaded: seed, start, expose the reward globals.
START_JS = """([seed, maxTime]) => {
  if (typeof core === 'undefined' || typeof genProblem === 'undefined') return {error: 'not a MiniWoB page'};
  if (core.cover_div == null) core.startEpisode();
  if (!core.__synthWrapped) {
    const original = core.endEpisode;
    core.endEpisode = function (reward, timeProportional, reason) {
      if (core.EP_TIMER !== null) window.__synthWob = {tp: !!timeProportional};
      return original.apply(this, arguments);
    };
    core.__synthWrapped = true;
  }
  window.__synthWob = {tp: false};
  if (maxTime) core.EPISODE_MAX_TIME = maxTime;
  Math.seedrandom(String(seed));
  core.startEpisodeReal();
  // The reward display sits right of the 160 px task area: hidden, the page is no wider than
  // the viewport, so a widget that takes focus while wider (a dialog) cannot scroll it away.
  const display = document.getElementById('reward-display');
  if (display) display.style.display = 'none';
  window.scrollTo(0, 0);
  window.__synthPageState = () => ({
    done: !!WOB_DONE_GLOBAL,
    reward: Number(WOB_REWARD_GLOBAL),
    raw_reward: Number(WOB_RAW_REWARD_GLOBAL),
    reason: WOB_REWARD_REASON == null ? '' : String(WOB_REWARD_REASON),
    time_proportional: !!window.__synthWob.tp,
    utterance: core.getUtterance(),
    episode: WOB_EPISODE_ID,
  });
  return window.__synthPageState();
}"""

#: The page's own timeout, called on the last step under the step clock (a no-op once done).
TIMEOUT_JS = "() => { if (window.core && core.EP_TIMER !== null) core.endEpisode(-1, false, 'timed out'); }"

_EMPTY_STATE = {"done": False, "reward": 0.0, "raw_reward": 0.0, "reason": "", "time_proportional": False,
                "utterance": "", "episode": 0}


def miniwob_html() -> Path:
    """The ``html`` folder of the installed ``miniwob`` package (found without importing it).

    Raises:
        MiniWoBMissingError: the package is not installed.
    """
    spec = importlib.util.find_spec("miniwob")
    if spec is None or not spec.submodule_search_locations:
        raise MiniWoBMissingError(
            "MiniWoB++ tasks need the miniwob package (its task pages): pip install 'synth[browser]'."
        )
    html = Path(list(spec.submodule_search_locations)[0]) / "html"
    if not (html / "core" / "core.js").is_file():
        raise MiniWoBMissingError(f"the miniwob package at {html.parent} has no html/core/core.js.")
    return html


def parse_fields(task: str, utterance: str) -> dict[str, str]:
    """The fields an instruction names (``target``, ``username``, ...).

    ``click-checkboxes`` gives ``target 0``, ``target 1``, ... (none for ``Select nothing``).

    >>> parse_fields("login-user", 'Enter the username "kasie" and the password "x9" into the text fields and press login.')
    {'username': 'kasie', 'password': 'x9'}
    >>> parse_fields("click-checkboxes", "Select ab, cd and click Submit.")
    {'target 0': 'ab', 'target 1': 'cd'}
    """
    spec = MINIWOB_TASKS[task]
    m = re.fullmatch(spec.utterance, utterance.strip())
    if m is None:
        return {}
    fields = {k: v for k, v in m.groupdict().items() if k != "targets"}
    if "targets" in m.groupdict():
        raw = m.group("targets")
        names = [] if raw == "nothing" else re.split(r", ?", raw)
        fields.update({f"target {i}": n for i, n in enumerate(names)})
    return fields


class MiniWoBTask(Task):
    """A MiniWoB++ page: the page sets the problem, says the instruction and judges it.

    Args:
        level: Unused (one level).
        miniwob_task: A key of :data:`MINIWOB_TASKS`.
        clock: ``"steps"`` (default) or ``"wall"`` (see the module docstring).
        reward: ``"page"`` (the page's reward, time-scaled as the page does), ``"raw"`` (the page's
            reward before time scaling) or ``"binary"`` (1 for a full success, else -1 at the end).

    Raises:
        ConfigError: an unknown task, clock or reward.
        MiniWoBMissingError: the miniwob package is not installed.
    """

    name = "miniwob"
    LEVELS = ({},)
    #: A nudge can change what the page reports (hover handlers, the wall clock): always drain.
    quiet_moves: ClassVar[bool] = False

    def __init__(self, level: int = 0, *, miniwob_task: str = "click-test", clock: str = "steps",
                 reward: str = "page", **options: Any):
        super().__init__(level, **options)
        check_choice("miniwob_task", miniwob_task, tuple(MINIWOB_TASKS))
        check_choice("miniwob_clock", clock, MINIWOB_CLOCKS)
        check_choice("miniwob_reward", reward, MINIWOB_REWARDS)
        self.spec = MINIWOB_TASKS[miniwob_task]
        self.clock = clock
        self.reward_mode = reward
        self.static_folder = miniwob_html()
        self.horizon = self.spec.max_steps  # the env sets its max_steps here
        self.timeout_script = TIMEOUT_JS if clock == "steps" else None
        self.fields: dict[str, str] = {}
        self._t = 0

    @property
    def keys(self) -> tuple[str, ...]:
        return self.spec.keys

    @property
    def max_steps(self) -> int:
        return self.spec.max_steps

    def setup(self, web: Web, rng: np.random.Generator) -> Episode:
        seed = int(rng.integers(2**31))
        return Episode(
            start_url=f"http://{LOCAL_HOST}/miniwob/{self.spec.name}.html",
            cursor=CursorStart(),
            goal={"task": self.spec.name, "seed": seed},
            wait_until="load",
            start_script=START_JS,
            start_arg=[seed, _FAR_MS if self.clock == "steps" else None],
        )

    def begin(self, info: dict[str, Any]) -> None:
        super().begin(info)
        self._t = 0
        self.fields = parse_fields(self.spec.name, info["utterance"])

    def resolve_text(self, text: str) -> str:
        """A typing token (``<target>``) becomes the value the instruction names."""
        if text.startswith("<") and text.endswith(">") and len(text) > 2:
            return self.fields.get(text[1:-1], "")
        return text

    def page_info(self, state: dict | None) -> dict[str, Any]:
        """The info keys of a MiniWoB page: ``utterance``, ``fields`` and ``miniwob``."""
        st = {**_EMPTY_STATE, **(state or {})}
        return {"utterance": st["utterance"], "fields": parse_fields(self.spec.name, st["utterance"]),
                "miniwob": {k: st[k] for k in _EMPTY_STATE if k != "utterance"}}

    def evaluate(self, info: dict[str, Any], submissions: list[Submission]) -> Outcome:
        self._t += 1
        st = info["miniwob"]
        if not st["done"]:
            return Outcome()
        raw = float(st["raw_reward"])
        if self.reward_mode == "raw":
            reward = raw
        elif self.reward_mode == "binary":
            reward = 1.0 if raw >= 1.0 else -1.0
        elif self.clock == "wall":
            reward = float(st["reward"])
        else:
            reward = raw * max(0.0, 1.0 - self._t / self.horizon) if st["time_proportional"] else raw
        timed_out = self.clock == "steps" and st["reason"] == "timed out"
        return Outcome(reward=reward, terminated=not timed_out, success=raw >= 1.0)
