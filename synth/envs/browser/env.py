"""BrowserEnv: a Gymnasium environment over a real headless Chromium and its own local web."""

from __future__ import annotations

import base64
import copy
import io
import logging
import threading
import time
import weakref
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

import gymnasium as gym
import numpy as np
from PIL import Image

from synth.envs.browser.chromium import Chromium, finalize_chromium
from synth.envs.browser.config import BrowserEnvConfig
from synth.envs.browser.server import LocalWebServer
from synth.envs.browser.sites import LOCAL_HOST, TLD, generate_web
from synth.envs.browser.tasks import CursorStart, Episode, Outcome, make_task, page_key
from synth.envs.common import ActionCodec, Op, draw_cursor, foveate, observation_space
from synth.errors import ConfigError

log = logging.getLogger(__name__)

_INSTRUMENT = (Path(__file__).with_name("instrument.js")).read_text()


class BrowserCrashError(RuntimeError):
    """The browser died again right after a restart: something is wrong beyond one crash."""


class _Deadline:
    """Kill the browser if the guarded block outlives ``seconds``.

    Playwright's CDP calls have no timeout of their own; killing the browser makes any call
    in flight fail at once, which turns a hang into an error the env recovers from.
    """

    def __init__(self, seconds: float, kill):
        self.seconds = seconds
        self.kill = kill
        self.fired = False
        self._timer: threading.Timer | None = None

    def _fire(self):
        self.fired = True
        self.kill()

    def __enter__(self):
        self._timer = threading.Timer(self.seconds, self._fire)
        self._timer.daemon = True
        self._timer.start()
        return self

    def __exit__(self, *exc):
        self._timer.cancel()
        return False


# Info values keep one type across steps (vector envs stack them): "nothing" is an empty
# record, never None.
_NO_CLICK = {"text": "", "tag": "", "rect": [0, 0, 0, 0], "href": ""}
_NO_FOCUS = {"tag": "", "name": ""}

#: The ``utterance`` of ``utterance_in_obs``: printable ASCII, at most this many characters.
UTTERANCE_MAX = 256
UTTERANCE_CHARSET = "".join(chr(c) for c in range(32, 127))


class BrowserEnv(gym.Env):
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
    (:meth:`~synth.envs.browser.tasks.Task.reward`, as Minigrid's ``_reward()``); the env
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

    # ------------------------------------------------------------------ browser plumbing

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

    def _on_route(self, route) -> None:
        url = route.request.url
        parts = urlsplit(url)
        host = parts.hostname or ""
        local = parts.scheme == "http" and (host == LOCAL_HOST or host.endswith("." + TLD))
        if local or parts.scheme in ("data", "blob", "about"):
            route.continue_()
        else:
            self._blocked.append(url)
            route.abort("blockedbyclient")

    def _on_binding(self, source, event) -> None:
        if isinstance(event, dict):
            self._events.append(event)

    def _on_load(self) -> None:
        self._loads += 1

    def _launch(self) -> None:
        # Playwright keeps its callbacks alive; weak ones let an unclosed env be collected.
        ref = weakref.ref(self)

        def on_route(route):
            env = ref()
            if env is None:
                route.abort("blockedbyclient")
            else:
                env._on_route(route)

        def on_binding(source, event):
            env = ref()
            if env is not None:
                env._on_binding(source, event)

        def on_load():
            env = ref()
            if env is not None:
                env._on_load()

        def on_crash(_page):
            env = ref()
            if env is not None:
                env._crashed = True

        page = self._chromium.launch(on_route, on_binding, on_load, _INSTRUMENT)
        page.on("crash", on_crash)
        page.set_default_timeout(self.config.nav_timeout_s * 1000)
        page.set_default_navigation_timeout(self.config.nav_timeout_s * 1000)
        self._crashed = False
        self._held = False
        self._last_contact = time.monotonic()

    def _restart(self, reason: str) -> None:
        self._restarts += 1
        msg = f"browser restarted: {reason}"
        log.warning("BrowserEnv: %s", msg)
        self._pending_warning = msg if self._pending_warning is None else self._pending_warning + "; " + msg
        self._chromium.shutdown_browser(graceful=False)
        self._launch()

    def _healthy(self) -> bool:
        if self._crashed or not self._chromium.alive():
            return False
        if time.monotonic() - self._last_contact > self.config.stale_after_s:
            try:
                with _Deadline(min(5.0, self.config.step_timeout_s), self._chromium.kill):
                    self._chromium.page.evaluate("1")
            except Exception:
                return False
        return True

    def _guarded(self, fn, what: str):
        """Run ``fn`` under the step deadline; on a browser failure restart and retry once."""
        from playwright.sync_api import Error as PlaywrightError

        if self._chromium.page is None and self._chromium.launches == 0:
            self._launch()
        elif not self._healthy():
            reason = "browser process gone" if not self._chromium.alive() else "page crashed or stale"
            self._restart(f"{reason} (noticed before {what})")
        for attempt in range(2):
            try:
                with _Deadline(self.config.step_timeout_s, self._chromium.kill) as dl:
                    out = fn()
                self._last_contact = time.monotonic()
                return out
            except PlaywrightError as exc:
                if attempt:
                    raise BrowserCrashError(
                        f"the browser failed again right after a restart during {what}: {exc}"
                    ) from exc
                why = (
                    f"{what} exceeded step_timeout_s={self.config.step_timeout_s}"
                    if dl.fired
                    else f"{what} failed: {str(exc).splitlines()[0]}"
                )
                self._restart(why)
        raise RuntimeError("unreachable: the retry loop returns or raises")

    # ------------------------------------------------------------------ episode state

    def _reset_episode_state(self) -> None:
        self._visited: set[str] = set()
        self._clicked: dict | None = None
        self._selection: dict = {"text": "", "sentences": []}
        self._links: list[dict] = []
        self._hover: str | None = None
        self._focus: dict | None = None
        self._scroll = (0, 0)
        self._url = "about:blank"
        self._page_state: dict | None = None
        self._blocked_episode_start = len(self._blocked)

    # ------------------------------------------------------------------ the step's exchange

    #: Click in one driver call (``mouse.click``: move, down, up) instead of a move, a down
    #: and an up, each a round trip (``bench/bench_browser.py ab`` measures both paths).
    merged_click: bool = True

    def _apply(self, op: Op, pos: tuple[int, int]) -> None:
        page = self._chromium.page
        mouse = page.mouse
        kind = op.kind
        if kind == "click" and self.merged_click:
            if self._held:
                mouse.up()
                self._held = False
            mouse.click(pos[0], pos[1])
            self._cursor = pos
            return
        if pos != self._cursor or kind == "move":
            mouse.move(pos[0], pos[1])
            self._cursor = pos
        if kind == "click":
            if self._held:
                mouse.up()
                self._held = False
            mouse.down()
            mouse.up()
        elif kind == "press":
            if not self._held:
                mouse.down()
                self._held = True
        elif kind == "release":
            if self._held:
                mouse.up()
                self._held = False
        elif kind == "scroll":
            mouse.wheel(0, op.dy)
        elif kind == "key":
            page.keyboard.press(op.text)
        elif kind == "type":
            page.keyboard.insert_text(self.task.resolve_text(op.text))

    def _drain(self, after_frames: bool = False) -> dict | None:
        """Pull the page's accumulated state; ``{"navigating": True}`` if a navigation won."""
        from playwright.sync_api import Error as PlaywrightError

        fn = "drainAfterFrames" if after_frames else "drain"
        try:
            return self._chromium.page.evaluate(
                f"() => window.__synth ? window.__synth.{fn}() : null"
            )
        except PlaywrightError as exc:
            # The document went away under the call: a navigation is in progress.
            if "context was destroyed" in str(exc) or "navigat" in str(exc).lower():
                return {"navigating": True, "lost": True}
            raise

    def _wait_load(self, loads_before: int) -> None:
        from playwright.sync_api import TimeoutError as PlaywrightTimeout

        if self._loads != loads_before:
            return
        try:
            self._chromium.page.wait_for_event(
                "domcontentloaded", timeout=self.config.nav_timeout_s * 1000
            )
        except PlaywrightTimeout:  # no navigation after all (a prevented click, a 204)
            pass

    def _sync_events(
        self, loads_before: int, url_before: str, after_frames: bool = False, quiet: bool = False
    ) -> tuple[list[dict], bool]:
        """Collect the events of the step, waiting for a navigation it started to load.

        A drain that reports a navigation in progress (a followed link, a submit, an unload)
        or that lost its document waits for the next document's ``domcontentloaded`` (at most
        ``nav_timeout_s``), then drains the new document.
        """
        page = self._chromium.page
        drains = []
        if quiet and self._loads == loads_before and page.url == url_before:
            # A nudge with no button held changes nothing a drain reports except the hovered
            # link, which the page pushes; skipping the round trip saves ~3 ms a step.
            return drains, False
        for i in range(4):
            d = self._drain(after_frames and i == 0)
            if d is not None and not d.get("lost"):
                drains.append(d)
            if d is None or not d.get("navigating"):
                break
            self._wait_load(loads_before)
        navigated = bool(self._loads != loads_before or page.url != url_before)
        if navigated and (not drains or drains[-1]["url"] != page.url):
            d = self._drain()
            if d is not None and not d.get("lost"):
                drains.append(d)
        return drains, navigated

    def _capture(self, drains: list | None = None, full: bool = False) -> np.ndarray:
        """The viewport, or with ``zoomed_clip`` only the fovea (zero-padded as ``foveate``).

        Args:
            drains: The step's drains, the latest of which says how far the page is scrolled
                (a clip is in document coordinates).
            full: The whole viewport even with ``zoomed_clip`` (``render``).
        """
        cfg = self.config
        params: dict[str, Any] = {"format": cfg.screenshot_format, "optimizeForSpeed": True}
        if cfg.screenshot_format == "jpeg":
            params["quality"] = cfg.jpeg_quality
        clip = self._clip and not full
        if clip:
            w, h = cfg.viewport
            zw, zh = cfg.fovea_size
            x, y = self._cursor
            left, top = x - zw // 2, y - zh // 2
            x0, y0, x1, y1 = max(left, 0), max(top, 0), min(left + zw, w), min(top + zh, h)
            sx, sy = self._scroll
            for d in drains or ():
                if d and d.get("scroll") is not None:
                    sx, sy = d["scroll"]
            params["clip"] = {"x": x0 + sx, "y": y0 + sy, "width": x1 - x0, "height": y1 - y0, "scale": 1}
        data = self._chromium.cdp.send("Page.captureScreenshot", params)["data"]
        img = Image.open(io.BytesIO(base64.b64decode(data))).convert("RGB")
        if clip:
            out = np.zeros((zh, zw, 3), np.uint8)
            part = np.asarray(img)[: y1 - y0, : x1 - x0]
            out[y0 - top : y0 - top + part.shape[0], x0 - left : x0 - left + part.shape[1]] = part
            self._frame_is_fovea = True
            return out
        self._frame_is_fovea = False
        if img.size != tuple(cfg.viewport):
            img = img.resize(tuple(cfg.viewport), Image.BILINEAR)
        return np.asarray(img)

    def _observe(self, frame: np.ndarray):
        cfg = self.config
        x, y = self._cursor
        obs = {}
        if cfg.observation_mode in ("full", "both"):
            fw, fh = cfg.full_size
            if (fw, fh) != tuple(cfg.viewport):
                full = np.asarray(Image.fromarray(frame).resize((fw, fh), Image.BILINEAR))
                full = full.copy()
            else:
                full = frame.copy()
            draw_cursor(full, x * fw // cfg.viewport[0], y * fh // cfg.viewport[1], self._held)
            obs["full"] = full
        if cfg.observation_mode in ("zoomed", "both"):
            zw, zh = cfg.fovea_size
            zoomed = frame.copy() if self._frame_is_fovea else foveate(frame, x, y, zw, zh)
            draw_cursor(zoomed, zw // 2, zh // 2, self._held)
            obs["zoomed"] = zoomed
        if cfg.utterance_in_obs:
            text = (self._page_state or {}).get("utterance", "")
            obs["utterance"] = "".join(c for c in text if c in UTTERANCE_CHARSET)[:UTTERANCE_MAX]
            return obs
        if cfg.observation_mode == "both":
            return obs
        return obs[cfg.observation_mode]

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

    def _absorb(self, drains: list[dict], navigated: bool, clicked_now: bool) -> dict[str, Any]:
        """Fold the step's events into the env's state (page and domain novelty); return the info."""
        dx = dy = 0
        for d in drains:
            if d.get("links") is not None:
                self._links = d["links"]
                for link in self._links:
                    host = urlsplit(link["href"]).hostname or ""
                    if host.endswith(TLD):
                        self._discovered.add(page_key(link["href"]))
            if d.get("selection") is not None:
                self._selection = d["selection"]
            sd = d.get("scrollDelta") or (0, 0)
            dx += int(sd[0])
            dy += int(sd[1])
            self._hover = (d.get("hover") or {}).get("href")
            self._focus = d.get("focus")
            self._scroll = tuple(int(v) for v in d.get("scroll", (0, 0)))
            if d.get("page") is not None:
                self._page_state = d["page"]
        if drains:
            self._url = drains[-1]["url"]
        for e in self._events:
            if e.get("type") == "hover":
                self._hover = e.get("href") or None
            if e.get("type") == "click":
                self._clicked = {
                    "text": e.get("text") or "",
                    "tag": e.get("tag") or "",
                    "rect": list(e.get("rect") or [0, 0, 0, 0]),
                    "href": e.get("href") or "",
                }
        self._events.clear()

        key = page_key(self._url)
        novel_page = key not in self._visited
        host = urlsplit(self._url).hostname or ""
        novel_domain = bool(host) and host not in self._seen_domains
        if self._url.startswith("http"):
            if novel_page:
                self._visited.add(key)
                self._discovered.add(key)
            if novel_domain:
                self._seen_domains.add(host)
        sentences = [s["text"] for s in self._selection.get("sentences", [])]
        covers = [float(s["covered"]) for s in self._selection.get("sentences", [])]
        warning, self._pending_warning = self._pending_warning, None
        blocked = self._blocked[self._blocked_episode_start :]
        info = {
            "url": self._url,
            "navigated": bool(navigated),
            "novel_page": bool(novel_page and self._url.startswith("http")),
            "novel_domain": novel_domain,
            "clicked": copy.deepcopy(self._clicked or _NO_CLICK),
            "clicked_now": bool(clicked_now),
            "scroll_delta": (dx, dy),
            "scroll": self._scroll,
            "selection": sentences,
            "selection_cover": covers,
            "selection_text": self._selection.get("text", ""),
            "hover_link": self._hover or "",
            "links": [dict(link) for link in self._links],
            "mouse_held": self._held,
            "cursor": tuple(self._cursor),
            "focus": copy.deepcopy(self._focus or _NO_FOCUS),
            "is_success": False,
            "goal": copy.deepcopy(self._episode.goal) if self._episode else {},
            "blocked_requests": len(blocked),
            "blocked_urls": blocked[-10:],
            "warning": warning or "",
            "restarts": self._restarts,
            **self.task.page_info(self._page_state),
        }
        return info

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
