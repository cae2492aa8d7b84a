"""Driving a BrowserEnv's Chromium: launch, request filter, health, restarts, the action's input.

:class:`BrowserDriver` is a base of :class:`~synth.envs.browser.env.BrowserEnv`; its state is
the env's (``config``, ``task``, ``_chromium``, the cursor, the button, the restart count, all
set up in ``BrowserEnv.__init__``). Every call into the browser goes through
:meth:`BrowserDriver._guarded`: under a deadline (``step_timeout_s``) that kills a hung browser,
and, after a crash, a hang or a stale page, one restart and one retry.
:meth:`BrowserDriver._apply` turns an action's op into mouse and keyboard calls.
"""

from __future__ import annotations

import logging
import threading
import time
import weakref
from pathlib import Path
from urllib.parse import urlsplit

from synth.envs.browser.sites import LOCAL_HOST, TLD
from synth.envs.common import Op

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


class BrowserDriver:
    """Launching, guarding and driving a :class:`~synth.envs.browser.env.BrowserEnv`'s Chromium."""

    # ------------------------------------------------------------------ browser plumbing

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

    # ------------------------------------------------------------------ the step's action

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
