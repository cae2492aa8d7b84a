"""Reading a BrowserEnv's page: its events into the step's info, its pixels into the observation.

:class:`PageReader` is a base of :class:`~synth.envs.browser.env.BrowserEnv`; its state is the
env's (``config``, ``task``, ``_chromium``, the cursor, the button, the episode's page state set
by :meth:`PageReader._reset_episode_state`). The page's
injected script (``instrument.js``) accumulates what happened (clicks, scrolls, the selection,
the hovered link, the page's links and state); a *drain* pulls it, waiting for a navigation the
step started to load; :meth:`PageReader._absorb` folds the drains into the episode's page state
and the info dict. :meth:`PageReader._capture` takes the screenshot and
:meth:`PageReader._observe` makes the observation of it.
"""

from __future__ import annotations

import base64
import copy
import io
from typing import Any
from urllib.parse import urlsplit

import numpy as np
from PIL import Image

from synth.envs.browser.sites import TLD
from synth.envs.browser.task_base import page_key
from synth.envs.common import draw_cursor, foveate

# Info values keep one type across steps (vector envs stack them): "nothing" is an empty
# record, never None.
_NO_CLICK = {"text": "", "tag": "", "rect": [0, 0, 0, 0], "href": ""}
_NO_FOCUS = {"tag": "", "name": ""}

#: The ``utterance`` of ``utterance_in_obs``: printable ASCII, at most this many characters.
UTTERANCE_MAX = 256
UTTERANCE_CHARSET = "".join(chr(c) for c in range(32, 127))


class PageReader:
    """What a :class:`~synth.envs.browser.env.BrowserEnv`'s page reports: events, info, frames."""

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

    # ------------------------------------------------------------------ events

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

    # ------------------------------------------------------------------ frames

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
