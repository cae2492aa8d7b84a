"""BrowserEnv: a Gymnasium environment over a real headless Chromium and its own local web.

This module holds the env class, its Gymnasium API (make, reset, step, render, close) and the
weighing of the task's reward terms. Its two other bases drive the browser
(:class:`~synth.envs.browser.driver.BrowserDriver`: launch, deadline, restart, the action's
input) and read the page (:class:`~synth.envs.browser.page.PageReader`: events, info, frames,
the observation).
"""

from __future__ import annotations

import time
import weakref
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

import gymnasium as gym
import numpy as np

from synth.envs.browser.chromium import Chromium, finalize_chromium
from synth.envs.browser.config import BrowserEnvConfig
from synth.envs.browser.driver import BrowserCrashError, BrowserDriver
from synth.envs.browser.page import UTTERANCE_CHARSET, UTTERANCE_MAX, PageReader
from synth.envs.browser.server import LocalWebServer
from synth.envs.browser.sites import LOCAL_HOST, TLD, generate_web
from synth.envs.browser.task_base import CursorStart, Episode, Outcome, page_key
from synth.envs.browser.tasks import make_task
from synth.envs.common import ActionCodec, draw_cursor, observation_space
from synth.errors import ConfigError

__all__ = ["BrowserCrashError", "BrowserEnv", "UTTERANCE_CHARSET", "UTTERANCE_MAX"]


class BrowserEnv(BrowserDriver, PageReader, gym.Env):
    """A real Chromium, its own multi-site local web, and tasks on it.

    Each instance launches its own headless Chromium (Debian's, through Playwright) on a fresh
    profile folder, and its own HTTP server on a random free port of 127.0.0.1 serving a web
    generated from the reset seed: several domains (``news.synth.test``, ``wiki.synth.test``,
    ...), linked pages with long text, single- and multi-page forms. Chromium may reach nothing
    else: every request is filtered (counted in ``info["blocked_requests"]``), the local server
    is its proxy and refuses other hosts, and no host name resolves. An injected script reports
    clicks, scrolls, selections (as whole sentences), hovered links and the page's links.

    ## Action Space

    ``action_mode="relative"`` (default): ``Discrete(13 + len(keys))``.

    | Num | Action | Effect |
    |-----|--------|--------|
    | 0-7 | move up, up-right, right, down-right, down, down-left, left, up-left | cursor moves
      ``cursor_step`` px (both axes on diagonals), clamped to the viewport; drags while held |
    | 8 | click | press and release the left button at the cursor (releases first if held) |
    | 9 | press | left button down at the cursor (starts a drag / selection); no-op if held |
    | 10 | release | left button up (ends a drag); no-op if not held |
    | 11 | scroll up | wheel ``-scroll_step`` px at the cursor |
    | 12 | scroll down | wheel ``+scroll_step`` px at the cursor |
    | 13+i | key ``keys[i]`` | ``Tab``/``Enter``/``Backspace``/... are pressed; a character
      or token is typed into the focused element |

    ``action_mode="absolute"``: ``MultiDiscrete([columns, rows, 5 + len(keys)])``: move the
    pointer to the centre of grid cell (column, row) (one cell a pixel by default), then do
    op: 0 click, 1 press, 2 release, 3 scroll up, 4 scroll down, 5+i key ``keys[i]``.

    ## Observation Space

    RGB ``uint8`` arrays, height x width x 3, with the cursor drawn in (red while the button is
    held; headless Chromium draws none):

    * ``full``: the viewport resized to ``full_size`` (default ``(120, 160, 3)``);
    * ``zoomed``: a ``fovea_size`` crop centred on the cursor, zero-padded at the edges
      (default ``(96, 96, 3)``);
    * ``both``: ``Dict(full=..., zoomed=...)``.

    ## Rewards

    Exploration (``task="explore"``), weights in ``reward_weights``: ``domain`` (1.0) for a
    domain never seen by this instance, ``page`` (0.2) for a page new in this episode,
    ``scroll`` (0.02) for scrolling at least ``min_scroll_px`` past the deepest point seen on
    the page, ``selection`` (0.1) for each newly selected sentence of at least
    ``min_selection_chars`` characters. Goal tasks default to their own reward only (``task``
    weight 1.0: 1 on success). The task computes the terms
    (:meth:`~synth.envs.browser.task_base.Task.reward`, as Minigrid's ``_reward()``); the env
    weighs them and reports them in ``info["reward_terms"]``.

    ## Starting State

    The task's start page (the reset seed fixes web, task and cursor start), or
    ``reset(options={"start": "seen"})`` for a page this instance discovered earlier (same web
    as the last episode), or ``options={"start": url}``.

    ## Episode End

    ``terminated`` when the task says so (success, or a wrongly filled form submitted);
    ``truncated`` after ``max_steps`` steps.

    ## Info

    Every step: ``url``, ``navigated``, ``novel_page`` (in the episode), ``novel_domain`` (in
    this instance's history), ``clicked`` (last clicked element: ``text``, ``tag``, ``rect``
    ``[x, y, w, h]``, ``href``; empty strings before any click) and ``clicked_now``, ``scroll_delta``
    ``(dx, dy)``, ``scroll``, ``selection`` (the selection as whole sentences),
    ``selection_cover`` (fraction of each sentence selected), ``selection_text``,
    ``hover_link`` (``""`` when none), ``links`` (``href``/``text`` of the page's links), ``mouse_held``,
    ``cursor``, ``focus``, ``is_success``, ``goal``, ``blocked_requests``,
    ``blocked_urls``, ``warning`` (a restart, else ``""``), ``restarts``, ``reward_terms``,
    ``action_name`` and ``timing_ms`` (action, events, screenshot).

    ## Registered Configurations

    * ``BrowserEnv-v0``: explore, full frame, relative actions.
    * ``BrowserEnv-Zoomed-v0``, ``BrowserEnv-Both-v0``, ``BrowserEnv-Absolute-v0``.
    * ``BrowserEnv-Form-L{0..4}-v0``: the form task (zoomed 96 x 96), levels 0 to 4.
    * ``BrowserEnv-Navigate-L{0..2}-v0``, ``BrowserEnv-Select-L{0..2}-v0`` (zoomed).
    * ``BrowserEnv-MiniWoB-<task>-v0``: a MiniWoB++ page of the ``miniwob`` package, its own
      reward and instruction (``info["utterance"]``, ``info["miniwob"]``); see
      :mod:`synth.envs.browser.miniwob`.

    Any field of :class:`~synth.envs.browser.config.BrowserEnvConfig` can be passed to
    ``gymnasium.make``.

    Args:
        **kwargs: fields of :class:`~synth.envs.browser.config.BrowserEnvConfig`.

    Raises:
        ConfigError: an unknown or invalid argument (a ``ValueError``), with the closest
            valid name for a misspelt one.
        ChromiumMissingError: Chromium or playwright is not installed.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, **kwargs: Any):
        self.config = cfg = BrowserEnvConfig.from_kwargs(**kwargs)
        self.render_mode = cfg.render_mode
        extra = {}
        if cfg.task == "miniwob":
            extra = {"miniwob_task": cfg.miniwob_task, "clock": cfg.miniwob_clock,
                     "reward": cfg.miniwob_reward}
        elif cfg.task == "form":
            extra = {"hint": cfg.form_hint}
        self.task = make_task(cfg.task, cfg.level, min_scroll_px=cfg.min_scroll_px,
                              min_selection_chars=cfg.min_selection_chars, **extra)
        keys = cfg.keys if cfg.keys is not None else self.task.keys
        self.codec = ActionCodec.build(
            cfg.action_mode, cfg.viewport, cfg.cursor_step, cfg.scroll_step, keys, cfg.absolute_grid
        )
        self.action_space = self.codec.space
        self.observation_space = observation_space(
            cfg.observation_mode, cfg.full_size, cfg.fovea_size
        )
        if cfg.utterance_in_obs:
            images = self.observation_space
            if not isinstance(images, gym.spaces.Dict):
                images = gym.spaces.Dict({cfg.observation_mode: images})
            self.observation_space = gym.spaces.Dict(
                {**images.spaces, "utterance": gym.spaces.Text(UTTERANCE_MAX, charset=UTTERANCE_CHARSET)}
            )
        self.max_steps = cfg.max_steps or self.task.max_steps
        self.task.horizon = self.max_steps
        self.weights = cfg.weights()
        self._start_folder, self._start_path = self._local_start(cfg.start_url)
        if self._start_folder is None and self.task.static_folder is not None:
            self._start_folder = Path(self.task.static_folder)

        self._web = generate_web(0, cfg.n_domains, cfg.pages_per_domain)
        self.server = LocalWebServer(self._web, folder=self._start_folder)
        self._chromium = Chromium(
            cfg.chromium_path, cfg.viewport, self.server.port, cfg.launch_timeout_s
        )
        self._finalizer = weakref.finalize(
            self, _finalize, self._chromium.profile, self._chromium._watchdog, self.server
        )
        # Instance state (never shared between instances).
        self._seen_domains: set[str] = set()
        self._discovered: set[str] = set()
        self._events: list[dict] = []
        self._loads = 0
        self._crashed = False
        self._blocked: list[str] = []
        self._restarts = 0
        self._pending_warning: str | None = None
        self._last_contact = time.monotonic()
        self._frame: np.ndarray | None = None
        self._frame_is_fovea = False
        self._clip = cfg.zoomed_clip and cfg.observation_mode == "zoomed"
        self._episode: Episode | None = None
        self._cursor = (cfg.viewport[0] // 2, cfg.viewport[1] // 2)
        self._held = False
        self._steps = 0
        self._closed = False
        self._reset_episode_state()
        # The browser starts at the first reset: making an env (to read its spaces, in a
        # vector env's parent, in check_env's close check) costs no Chromium.

    @staticmethod
    def _local_start(start_url: str | None) -> tuple[Path | None, str | None]:
        if start_url is None or start_url.startswith(("http://", "https://")):
            if start_url and not (urlsplit(start_url).hostname or "").endswith(TLD):
                raise ConfigError(
                    f"start_url {start_url!r} is outside the local web; BrowserEnv reaches "
                    f"only *.{TLD} and local files. Pass a local file or folder instead."
                )
            return None, None
        path = Path(start_url.removeprefix("file://")).expanduser().resolve()
        if not path.exists():
            raise ConfigError(f"start_url {start_url!r}: no such file or folder.")
        if path.is_dir():
            return path, "/"
        return path.parent, "/" + path.name

    # ------------------------------------------------------------------ Gymnasium API

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Start an episode (see the class docstring, Starting State).

        Args:
            seed: Seeds the env's generator; the same seed gives the same web, task and cursor.
            options: ``{"start": "seen"}`` or ``{"start": url}``.

        Returns:
            ``(observation, info)``.

        Raises:
            ConfigError: an unknown option.
        """
        super().reset(seed=seed)
        options = dict(options or {})
        start = options.pop("start", None)
        if options:
            raise ConfigError(f"unknown reset options {sorted(options)}; the only one is 'start'.")
        cfg = self.config
        rng = self.np_random
        seen = start == "seen" and self._discovered and self._episode is not None
        if not seen:
            web_seed = cfg.site_seed if cfg.site_seed is not None else int(rng.integers(2**31))
            self._web = generate_web(web_seed, cfg.n_domains, cfg.pages_per_domain)
            self._episode = self.task.setup(self._web, rng)
            self.server.web = self._web
        if seen:
            start_url = sorted(self._discovered)[int(rng.integers(len(self._discovered)))]
        elif isinstance(start, str) and start != "seen":
            start_url = start
        elif self._start_path is not None:
            start_url = f"http://{LOCAL_HOST}{self._start_path}"
        elif cfg.start_url is not None:
            start_url = cfg.start_url
        else:
            start_url = self._episode.start_url
        self.server.clear_submissions()
        self._reset_episode_state()
        self._steps = 0
        self._events.clear()
        cursor_rng = rng.integers(0, 2**31, size=2)
        episode = self._episode
        # The task's start script belongs to its own page, not to a page reset(start=...) opens.
        page_start = not seen and not (isinstance(start, str) and start != "seen")

        def go():
            page = self._chromium.page
            if self._held:
                page.mouse.up()
                self._held = False
            page.goto(start_url, wait_until=episode.wait_until)
            if episode.start_script and page_start:
                started = page.evaluate(episode.start_script, episode.start_arg)
                if isinstance(started, dict) and started.get("error"):
                    raise ConfigError(f"{start_url}: {started['error']}")
            drains = [self._drain()]
            self._cursor = self._cursor_start(self._episode.cursor, cursor_rng)
            page.mouse.move(*self._cursor)
            drains.append(self._drain())
            return drains, self._capture(drains)

        t0 = time.perf_counter()
        drains, frame = self._guarded(go, "reset")
        self._events.clear()  # clicks of the previous page do not belong to this episode
        info = self._open([d for d in drains if d])
        info["timing_ms"] = {"reset": (time.perf_counter() - t0) * 1000}
        info["action_name"] = "reset"
        self._frame = frame
        return self._observe(frame), info

    def _cursor_start(self, start: CursorStart, draw) -> tuple[int, int]:
        w, h = self.config.viewport
        rng = np.random.default_rng(int(draw[0]))
        if start.random:
            return int(rng.integers(w)), int(rng.integers(h))
        if start.selector or start.text:
            rect = self._chromium.page.evaluate(
                "([s, t]) => window.__synth ? window.__synth.rect(s, t) : null",
                [start.selector, start.text],
            )
            if rect:
                x, y, rw, rh = rect
                cx = x + 4 if start.where == "start" else x + rw / 2
                cy = y + rh / 2
                j = start.jitter
                if j:
                    cx += int(rng.integers(-j, j + 1))
                    cy += int(rng.integers(-j, j + 1))
                return int(min(max(cx, 0), w - 1)), int(min(max(cy, 0), h - 1))
        if start.point is not None:
            return start.point
        return w // 2, h // 2

    def step(self, action):
        """Do one action and return ``(observation, reward, terminated, truncated, info)``."""
        if self._episode is None:
            raise RuntimeError("call reset() before step()")
        pos, op = self.codec.decode(action, self._cursor)
        self._steps += 1
        timing = {}

        def exchange():
            page = self._chromium.page
            loads, url = self._loads, page.url
            t0 = time.perf_counter()
            self._apply(op, pos)
            if self._steps >= self.max_steps and self.task.timeout_script:
                page.evaluate(self.task.timeout_script)
            t1 = time.perf_counter()
            # A clip needs the page's scroll of this step: no skipped drain with zoomed_clip.
            quiet = op.kind == "move" and not self._held and self.task.quiet_moves and not self._clip
            drains, navigated = self._sync_events(loads, url, op.kind == "scroll", quiet)
            t2 = time.perf_counter()
            frame = self._capture(drains)
            t3 = time.perf_counter()
            timing.update(action=(t1 - t0) * 1e3, events=(t2 - t1) * 1e3, screenshot=(t3 - t2) * 1e3)
            return drains, navigated, frame

        restarts = self._restarts
        drains, navigated, frame = self._guarded(exchange, "step")
        if self._restarts != restarts:
            # The browser was replaced: put it back on the page the episode was on.
            def recover():
                ep = self._episode
                url = self._url if self._url.startswith("http") else ep.start_url
                self._chromium.page.goto(url, wait_until=ep.wait_until)
                if ep.start_script and page_key(url) == page_key(ep.start_url):
                    # The page's own episode state died with it: start the same instance again.
                    self._chromium.page.evaluate(ep.start_script, ep.start_arg)
                self._chromium.page.mouse.move(*self._cursor)
                drains = [self._drain()]
                return drains, True, self._capture(drains)

            drains, navigated, frame = self._guarded(recover, "recovery")
        reward, outcome, info = self._judge(drains, navigated)
        info["action_name"] = op.name
        info["timing_ms"] = timing
        t = time.perf_counter()
        obs = self._observe(frame)
        timing["observe"] = (time.perf_counter() - t) * 1e3
        self._frame = frame
        truncated = self._steps >= self.max_steps and not outcome.terminated
        return obs, reward, bool(outcome.terminated), bool(truncated), info

    def _open(self, drains: list[dict]) -> dict[str, Any]:
        """Fold the start page's events in; the start page earns nothing. Returns the info."""
        info = self._absorb(drains, navigated=True, clicked_now=False)
        self._visited.add(page_key(self._url))
        info["novel_page"] = True
        self.task.begin(info)
        info["reward_terms"] = {k: 0.0 for k in self.weights}
        return info

    def _judge(self, drains: list[dict], navigated: bool) -> tuple[float, Outcome, dict[str, Any]]:
        """Fold a step's events in and judge it: ``(reward, the task's outcome, info)``."""
        clicked_now = any(e.get("type") == "click" for e in self._events)
        info = self._absorb(drains, navigated, clicked_now)
        outcome: Outcome = self.task.evaluate(info, self.server.submissions())
        terms = self.task.reward(info, outcome)
        reward = float(sum(self.weights[k] * v for k, v in terms.items()))
        info["is_success"] = bool(outcome.success)
        info["reward_terms"] = terms
        return reward, outcome, info

    def render(self):
        """The last frame at viewport resolution with the cursor drawn (``rgb_array``)."""
        if self._frame is None:
            return None
        w, h = self.config.viewport
        if self._frame.shape[:2] != (h, w):  # zoomed_clip: the last capture was the fovea only
            self._frame = self._guarded(lambda: self._capture(full=True), "render")
        frame = self._frame.copy()
        draw_cursor(frame, *self._cursor, held=self._held)
        return frame

    def close(self):
        """Close the browser and server and remove the profile; leaves no process behind."""
        if self._closed:
            return
        self._closed = True
        try:
            self._chromium.close()
        finally:
            self.server.close()
            self._finalizer.detach()

    # ------------------------------------------------------------------ helpers for agents

    @property
    def cursor(self) -> tuple[int, int]:
        """Cursor position in viewport pixels."""
        return tuple(self._cursor)

    @property
    def web(self):
        """The generated web of the current episode."""
        return self._web

    @property
    def browser_pids(self) -> list[int]:
        """PIDs of this instance's Chromium processes (for tests and monitoring)."""
        return self._chromium.pids()

    @property
    def profile_dir(self) -> str:
        """This instance's private Chromium profile folder."""
        return self._chromium.profile

    def element_rect(self, selector: str | None = None, text: str | None = None):
        """Viewport rectangle ``[x, y, w, h]`` of an element or text, or None.

        Privileged information for scripted agents and tests, not part of the observation.
        """
        return self._guarded(
            lambda: self._chromium.page.evaluate(
                "([s, t]) => window.__synth ? window.__synth.rect(s, t) : null", [selector, text]
            ),
            "element_rect",
        )

    def kill_browser(self) -> None:
        """SIGKILL this instance's browser, as a crash would (for fault-injection tests)."""
        self._chromium.kill()


def _finalize(profile, watchdog, server) -> None:
    """GC / interpreter-exit cleanup of an env that was never closed."""
    finalize_chromium(profile, watchdog)
    server.close()
