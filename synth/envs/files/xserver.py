"""One private X server per FilesEnv instance: Xvfb, its frame buffer, and XTest input.

Xvfb is started with ``-fbdir``: the screen lives in a memory-mapped XWD file inside the
instance folder, so a frame is a ``numpy`` view of that file (about 0.3 ms for 640 x 480, no
X round trip). Input goes through the XTEST extension with python-xlib, in process. Xvfb
picks a free display number itself (``-displayfd``), so instances never collide.
"""

from __future__ import annotations

import logging
import os
import shutil
import struct
import subprocess
import time
from pathlib import Path

import numpy as np

from synth.errors import SynthError
from synth.pipeline.children import spawn

log = logging.getLogger(__name__)

#: Debian packages FilesEnv runs, by the command each provides.
PACKAGES: dict[str, str] = {
    "Xvfb": "xvfb",
    "pcmanfm": "pcmanfm",
    "bwrap": "bubblewrap",
    "dbus-daemon": "dbus",
    "/usr/libexec/at-spi-bus-launcher": "at-spi2-core",
}

#: Key names of the action vocabulary (see :mod:`synth.envs.common`) to X keysym names.
KEYSYMS: dict[str, str] = {
    "Enter": "Return",
    "Backspace": "BackSpace",
    "Escape": "Escape",
    "Tab": "Tab",
    " ": "space",
    "Space": "space",
    "ArrowUp": "Up",
    "ArrowDown": "Down",
    "ArrowLeft": "Left",
    "ArrowRight": "Right",
    "Delete": "Delete",
    "F2": "F2",
    "Home": "Home",
    "End": "End",
    "ctrl": "Control_L",
    "alt": "Alt_L",
    "shift": "Shift_L",
}


class SystemPackageMissingError(SynthError, FileNotFoundError):
    """A program FilesEnv runs is not installed; the message names the Debian package."""


def check_programs(programs: tuple[str, ...] = tuple(PACKAGES)) -> None:
    """Raise :class:`SystemPackageMissingError` for the first program that is missing.

    >>> check_programs(("Xvfb",))  # doctest: +SKIP
    """
    for prog in programs:
        found = os.access(prog, os.X_OK) if prog.startswith("/") else shutil.which(prog)
        if not found:
            pkg = PACKAGES.get(prog, prog)
            raise SystemPackageMissingError(
                f"FilesEnv needs `{prog}`, which is not installed. Install Debian's package "
                f"with `apt-get install -y {pkg}` (or run `make system`, which installs "
                "everything the real-component environments need)."
            )


def read_xwd_geometry(path: str) -> tuple[int, int, int, int]:
    """``(offset, width, height, bytes_per_line)`` of the pixels of an XWD file."""
    with open(path, "rb") as fh:
        head = fh.read(100)
    fields = struct.unpack(">25I", head)
    header_size, width, height = fields[0], fields[4], fields[5]
    bits_per_pixel, bytes_per_line, ncolors = fields[11], fields[12], fields[19]
    if bits_per_pixel != 32:
        raise RuntimeError(f"Xvfb frame buffer has {bits_per_pixel} bits per pixel, expected 32")
    return header_size + 12 * ncolors, width, height, bytes_per_line


class Xvfb:
    """A private Xvfb display with a memory-mapped frame buffer.

    Args:
        folder: The instance folder; the frame buffer file goes into ``folder/fb``.
        size: ``(width, height)`` of the screen.
        timeout_s: Longest wait for the server to come up.
    """

    def __init__(self, folder: str, size: tuple[int, int], timeout_s: float = 10.0):
        check_programs(("Xvfb",))
        self.folder = folder
        self.size = tuple(size)
        fbdir = Path(folder) / "fb"
        fbdir.mkdir(exist_ok=True)
        read_fd, write_fd = os.pipe()
        w, h = self.size
        self.proc = spawn(
            ["Xvfb", "-displayfd", str(write_fd), "-screen", "0", f"{w}x{h}x24",
             "-fbdir", str(fbdir), "-nolisten", "tcp", "-noreset", "-nocursor"],
            pass_fds=(write_fd,), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            start_new_session=True,
        )
        os.close(write_fd)
        self.display = self._read_display(read_fd, timeout_s)
        self.name = f":{self.display}"
        self.socket = f"/tmp/.X11-unix/X{self.display}"
        offset, fw, fh, stride = read_xwd_geometry(str(fbdir / "Xvfb_screen0"))
        self._fb = np.memmap(fbdir / "Xvfb_screen0", dtype=np.uint8, mode="r",
                             offset=offset, shape=(fh, stride))
        self._fw, self._fh = fw, fh
        self.xlib = XInput(self.name)

    def _read_display(self, fd: int, timeout_s: float) -> int:
        deadline = time.monotonic() + timeout_s
        buf = b""
        os.set_blocking(fd, False)
        try:
            while time.monotonic() < deadline:
                try:
                    chunk = os.read(fd, 16)
                except BlockingIOError:
                    chunk = None
                if chunk:
                    buf += chunk
                    if buf.endswith(b"\n"):
                        return int(buf)
                elif chunk == b"" or self.proc.poll() is not None:
                    break
                time.sleep(0.01)
        finally:
            os.close(fd)
        self.proc.kill()
        raise RuntimeError(f"Xvfb did not start within {timeout_s} s (exit {self.proc.poll()})")

    def frame(self) -> np.ndarray:
        """The screen as a new ``(height, width, 3)`` uint8 RGB array."""
        px = self._fb[:, : self._fw * 4].reshape(self._fh, self._fw, 4)
        return np.ascontiguousarray(px[:, :, 2::-1])

    def raw(self) -> np.ndarray:
        """A view of the frame buffer (BGRX) for cheap change detection."""
        return self._fb

    def alive(self) -> bool:
        """Whether the server is running."""
        return self.proc.poll() is None

    def close(self) -> None:
        """Stop the server (SIGKILL; it holds nothing worth flushing)."""
        try:
            self.xlib.close()
        except Exception as exc:  # a dead server closes the connection itself
            log.debug("closing the X connection: %s", exc)
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait()
        self._fb = None


class XInput:
    """XTest input and window queries on one display (python-xlib)."""

    def __init__(self, display: str):
        from Xlib import X, XK, display as xdisplay
        from Xlib.ext import xtest

        self._X, self._XK, self._xtest = X, XK, xtest
        self.d = xdisplay.Display(display)
        self.root = self.d.screen().root
        self._net_wm_name = self.d.intern_atom("_NET_WM_NAME")
        self._utf8 = self.d.intern_atom("UTF8_STRING")

    def close(self) -> None:
        self.d.close()

    def move(self, x: int, y: int) -> None:
        self._xtest.fake_input(self.d, self._X.MotionNotify, x=int(x), y=int(y))
        self.d.sync()

    def button(self, down: bool, button: int = 1) -> None:
        kind = self._X.ButtonPress if down else self._X.ButtonRelease
        self._xtest.fake_input(self.d, kind, button)
        self.d.sync()

    def click(self, button: int = 1) -> None:
        self.button(True, button)
        self.button(False, button)

    def _keycode(self, keysym_name: str) -> tuple[int, bool]:
        ks = self._XK.string_to_keysym(keysym_name)
        if ks == 0 and len(keysym_name) == 1:
            ks = ord(keysym_name)
        for code, index in self.d.keysym_to_keycodes(ks):
            if index in (0, 1):
                return code, index == 1
        raise ValueError(f"no key on the X keyboard types {keysym_name!r}")

    def _tap(self, code: int, shift: bool, mods: tuple[int, ...] = ()) -> None:
        X, fake = self._X, self._xtest.fake_input
        shift_code = self._keycode("Shift_L")[0] if shift else None
        for m in mods + ((shift_code,) if shift_code else ()):
            fake(self.d, X.KeyPress, m)
        fake(self.d, X.KeyPress, code)
        fake(self.d, X.KeyRelease, code)
        for m in reversed(mods + ((shift_code,) if shift_code else ())):
            fake(self.d, X.KeyRelease, m)
        self.d.sync()

    def key(self, name: str) -> None:
        """Press a key or chord: ``Enter``, ``F2``, ``ctrl+c``, ``ctrl+shift+n``, ``alt+Up``."""
        parts = name.split("+") if "+" in name and len(name) > 1 else [name]
        mods = tuple(self._keycode(KEYSYMS[p])[0] for p in parts[:-1])
        last = parts[-1]
        code, shift = self._keycode(KEYSYMS.get(last, last))
        self._tap(code, shift, mods)

    def type(self, text: str) -> None:
        """Type ``text`` character by character on the US keyboard map."""
        for ch in text:
            sym = {" ": "space", ".": "period", "_": "underscore", "-": "minus", "/": "slash",
                   "~": "asciitilde"}.get(ch, ch)
            code, shift = self._keycode(sym)
            self._tap(code, shift)

    def windows(self) -> list[tuple[int, str, tuple[int, int, int, int]]]:
        """Mapped managed top-level windows, bottom to top: ``(id, title, (x, y, w, h))``."""
        out = []
        for w in self.root.query_tree().children:
            try:
                attrs = w.get_attributes()
                # Tooltips, menus and drag icons (override-redirect) are not windows to type
                # into: focusing a row's tooltip would swallow the next key.
                if attrs.map_state != self._X.IsViewable or attrs.override_redirect:
                    continue
                g = w.get_geometry()
                prop = w.get_full_property(self._net_wm_name, self._utf8)
                title = prop.value.decode("utf-8", "replace") if prop else (w.get_wm_name() or "")
            except Exception:  # a window destroyed while we look at it
                continue
            if g.width > 1 and g.height > 1:
                out.append((w.id, str(title), (g.x, g.y, g.width, g.height)))
        return out

    def focus(self, window_id: int) -> None:
        """Give keyboard focus to a window (there is no window manager to do it)."""
        w = self.d.create_resource_object("window", window_id)
        w.set_input_focus(self._X.RevertToPointerRoot, self._X.CurrentTime)
        w.configure(stack_mode=self._X.Above)
        self.d.sync()
