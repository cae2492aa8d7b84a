"""One private Chromium per env instance, driven through Playwright's sync API.

Each :class:`Chromium` owns a fresh profile folder under the system temp dir, a Chromium
launched with ``launch_persistent_context`` on it (Debian's ``/usr/bin/chromium``, never a
downloaded browser), and a watchdog process (:mod:`synth.envs.browser._watchdog`) that kills
the browser and removes the folder if the owning Python process disappears without closing it.
Every process of the instance carries the profile path on its command line, which is how they
are found, counted and killed.

The Playwright driver (one Node process) is shared by the instances of a Python process, as
Playwright intends; it is started with the first instance and stopped with the last.
"""

from __future__ import annotations

import logging
import os
import shutil
import subprocess
import sys
import tempfile
import threading
from pathlib import Path

from synth.envs.browser import _watchdog
from synth.errors import SynthError
from synth.pipeline.children import spawn

log = logging.getLogger(__name__)

DEFAULT_EXECUTABLE = "/usr/bin/chromium"

#: Environment variable whose value (letters and digits) goes into every profile folder's
#: name, and so onto the command line of every Chromium process of the instance: a test
#: session or a soak counts its own processes by it, not another job's Chromium beside it.
LABEL_VARIABLE = "SYNTH_BROWSERENV_LABEL"


def profile_prefix() -> str:
    """``synth-browserenv-`` followed by ``$SYNTH_BROWSERENV_LABEL-`` when that is set.

    >>> import os; os.environ[LABEL_VARIABLE] = "t0"; profile_prefix()
    'synth-browserenv-t0-'
    >>> del os.environ[LABEL_VARIABLE]; profile_prefix()
    'synth-browserenv-'
    """
    label = "".join(c for c in os.environ.get(LABEL_VARIABLE, "") if c.isascii() and c.isalnum())
    return f"synth-browserenv-{label}-" if label else "synth-browserenv-"

#: Flags for a quiet, isolated, fast headless Chromium. ``--disable-gpu-vsync`` and
#: ``--disable-frame-rate-limit`` let a screenshot follow an input event without waiting for
#: the next 60 Hz frame (13 ms instead of 28 ms a capture, measured here).
CHROMIUM_ARGS: tuple[str, ...] = (
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--no-default-browser-check",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-breakpad",
    "--disable-crash-reporter",
    "--disable-domain-reliability",
    "--disable-client-side-phishing-detection",
    "--disable-default-apps",
    "--disable-extensions",
    "--disable-smooth-scrolling",
    "--disable-gpu-vsync",
    "--disable-frame-rate-limit",
    "--disable-renderer-backgrounding",
    "--disable-background-timer-throttling",
    "--disable-backgrounding-occluded-windows",
    "--disable-features=Translate,MediaRouter,OptimizationHints,AutofillServerCommunication",
    "--force-webrtc-ip-handling-policy=disable_non_proxied_udp",
    "--metrics-recording-only",
    "--mute-audio",
    "--hide-scrollbars",
    "--font-render-hinting=none",
)


class ChromiumMissingError(SynthError, FileNotFoundError):
    """Chromium (or the playwright package) is not installed."""


def check_chromium(executable: str) -> None:
    """Raise :class:`ChromiumMissingError` with install instructions if it cannot run."""
    if not (os.path.isfile(executable) and os.access(executable, os.X_OK)):
        raise ChromiumMissingError(
            f"BrowserEnv needs Chromium at {executable}, which does not exist or is not "
            "executable. Install Debian's Chromium with `apt-get install -y chromium` "
            "(or pass chromium_path=... to the env). Do not run `playwright install`: "
            "BrowserEnv never downloads a browser."
        )
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError as exc:
        raise ChromiumMissingError(
            "BrowserEnv needs the playwright package: pip install 'synth[browser]' "
            "(it drives the system Chromium; no browser download)."
        ) from exc


class _Driver:
    """The process-wide Playwright driver, reference counted."""

    lock = threading.Lock()
    playwright = None
    manager = None
    users = 0
    owner_pid = 0

    @classmethod
    def acquire(cls):
        from playwright.sync_api import sync_playwright

        with cls.lock:
            if cls.playwright is not None and cls.owner_pid != os.getpid():
                # Inherited through fork (e.g. a vector env worker): the parent's driver
                # belongs to the parent; start our own.
                cls.playwright, cls.manager, cls.users = None, None, 0
            if cls.playwright is None:
                cls.manager = sync_playwright()
                cls.playwright = cls.manager.start()
                cls.owner_pid = os.getpid()
            cls.users += 1
            return cls.playwright

    @classmethod
    def release(cls) -> None:
        with cls.lock:
            if cls.playwright is None or cls.owner_pid != os.getpid():
                return
            cls.users -= 1
            if cls.users <= 0:
                manager, cls.playwright, cls.manager, cls.users = cls.manager, None, None, 0
                try:
                    manager.__exit__(None, None, None)
                except Exception as exc:  # a dead driver cannot be stopped twice
                    log.debug("stopping the playwright driver: %s", exc)


class Chromium:
    """A private headless Chromium: profile folder, browser, watchdog.

    Args:
        executable: Path of the Chromium binary.
        viewport: ``(width, height)`` in CSS pixels (device scale factor 1).
        proxy_port: Port of the instance's local server on 127.0.0.1, used as HTTP proxy.
        launch_timeout_s: Seconds to wait for the browser to come up.
        extra_args: More Chromium flags.
    """

    def __init__(
        self,
        executable: str,
        viewport: tuple[int, int],
        proxy_port: int,
        launch_timeout_s: float = 30.0,
        extra_args: tuple[str, ...] = (),
    ):
        check_chromium(executable)
        self.executable = executable
        self.viewport = viewport
        self.proxy_port = proxy_port
        self.launch_timeout_s = launch_timeout_s
        self.extra_args = tuple(extra_args)
        self.profile = tempfile.mkdtemp(prefix=profile_prefix())
        self.context = None
        self.page = None
        self.cdp = None
        self.browser_pid: int | None = None
        self._watchdog = spawn(  # outlives this process to sweep up after it: not killed with it
            [sys.executable, "-S", _watchdog.__file__, self.profile],
            die_with_owner=False,
            stdin=subprocess.PIPE,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            start_new_session=True,
            close_fds=True,
        )
        self._driver = None
        self.launches = 0

    # ---------------------------------------------------------------- processes

    def _exclude(self) -> tuple[int, ...]:
        return (self._watchdog.pid,) if self._watchdog else ()

    def pids(self) -> list[int]:
        """PIDs of this instance's browser processes (the watchdog excluded)."""
        return _watchdog.instance_pids(self.profile, self._exclude())

    def alive(self) -> bool:
        """Whether the browser process is still running (not killed, not a zombie)."""
        if self.browser_pid is None:
            return False
        try:
            with open(f"/proc/{self.browser_pid}/stat", "rb") as fh:
                state = fh.read().rsplit(b")", 1)[-1].split()[0]
        except OSError:
            return False
        return state != b"Z"

    def kill(self) -> None:
        """SIGKILL every process of this instance (the watchdog stays)."""
        _watchdog.kill_instance(self.profile, self._exclude())

    # ---------------------------------------------------------------- lifecycle

    def launch(self, on_route, on_binding, on_load, init_script: str):
        """Start the browser and return its page.

        Args:
            on_route: Playwright route handler applied to every request of the context.
            on_binding: Callback exposed to pages as ``window.__synthEmit``.
            on_load: Called on every main-frame ``domcontentloaded``.
            init_script: Source injected into every document before its scripts.
        """
        if self._driver is None:
            self._driver = _Driver.acquire()
        # A fresh profile each launch: a crashed browser leaves locks and session state.
        for child in Path(self.profile).iterdir():
            shutil.rmtree(child, ignore_errors=True) if child.is_dir() else child.unlink()
        w, h = self.viewport
        args = list(CHROMIUM_ARGS) + [
            # Only the local web resolves; the proxy is an IP literal and needs no lookup.
            "--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE 127.0.0.1",
            "--proxy-bypass-list=<-loopback>",
            f"--crash-dumps-dir={self.profile}/crash",
            f"--window-size={w},{h}",
        ] + list(self.extra_args)
        ctx = self._driver.chromium.launch_persistent_context(
            self.profile,
            executable_path=self.executable,
            headless=True,
            args=args,
            proxy={"server": f"http://127.0.0.1:{self.proxy_port}"},
            viewport={"width": w, "height": h},
            device_scale_factor=1,
            service_workers="block",
            accept_downloads=False,
            bypass_csp=True,
            locale="en-US",
            timezone_id="UTC",
            color_scheme="light",
            reduced_motion="reduce",
            timeout=self.launch_timeout_s * 1000,
            handle_sigint=False,
            handle_sigterm=False,
            handle_sighup=False,
        )
        self.context = ctx
        ctx.set_default_timeout(self.launch_timeout_s * 1000)
        ctx.route("**/*", on_route)
        ctx.expose_binding("__synthEmit", on_binding)
        ctx.add_init_script(script=init_script)
        page = ctx.pages[0] if ctx.pages else ctx.new_page()
        for extra in ctx.pages[1:]:
            extra.close()
        page.on("domcontentloaded", lambda _p: on_load())
        ctx.on("page", lambda p: p.close() if p is not self.page else None)
        self.page = page
        self.cdp = ctx.new_cdp_session(page)
        self.browser_pid = self._find_browser_pid()
        self.launches += 1
        return page

    def _find_browser_pid(self) -> int | None:
        for pid in self.pids():
            try:
                with open(f"/proc/{pid}/cmdline", "rb") as fh:
                    cmd = fh.read().split(b"\0")
            except OSError:
                continue
            if not any(a.startswith(b"--type=") for a in cmd) and b"chrom" in cmd[0]:
                return pid
        return None

    def shutdown_browser(self, graceful: bool = True) -> None:
        """Close the browser (gracefully if asked and it responds), then kill leftovers."""
        ctx, self.context, self.page, self.cdp = self.context, None, None, None
        if ctx is not None and graceful and self.alive():
            timer = threading.Timer(5.0, self.kill)  # a hung browser must not hang close()
            timer.start()
            try:
                ctx.close()
            except Exception as exc:
                log.debug("closing the browser context: %s", exc)
            finally:
                timer.cancel()
        self.kill()
        self.browser_pid = None

    def close(self) -> None:
        """Close the browser, stop the watchdog, remove the profile; safe to call twice."""
        self.shutdown_browser(graceful=True)
        if self._driver is not None:
            self._driver = None
            _Driver.release()
        wd, self._watchdog = self._watchdog, None
        if wd is not None:
            finalize_chromium(self.profile, wd)


def finalize_chromium(profile: str, watchdog: subprocess.Popen | None) -> None:
    """Kill everything of an instance without Playwright (safe from a GC finalizer)."""
    _watchdog.kill_instance(profile, (watchdog.pid,) if watchdog is not None else ())
    if watchdog is not None:
        try:
            watchdog.stdin.close()  # EOF: the watchdog cleans up (nothing left) and exits
            watchdog.wait(timeout=5)
        except (OSError, subprocess.TimeoutExpired):
            watchdog.kill()
            watchdog.wait(timeout=5)
    shutil.rmtree(profile, ignore_errors=True)


def chromium_pids() -> set[int]:
    """Every live Chromium process of the machine (zombies excluded), for leak checks."""
    out = set()
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/cmdline", "rb") as fh:
                cmd = fh.read()
            with open(f"/proc/{entry}/stat", "rb") as fh:
                state = fh.read().rsplit(b")", 1)[-1].split()[0]
        except (OSError, IndexError):
            continue
        exe = cmd.split(b"\0")[0]
        if state != b"Z" and (b"chromium" in exe or b"chrome" in exe):
            out.add(int(entry))
    return out
