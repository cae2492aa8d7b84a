"""The file manager of one FilesEnv instance: pcmanfm in a bubblewrap jail, and its a11y reader.

Per instance, inside the instance folder ``synth-filesenv-XXXX/``:

* ``home/``: the sandbox, mounted as ``/home/user`` (``HOME``) inside the jail. The generated
  tree, the file manager's settings (``.config``), its trash (``.local/share/Trash``) and every
  ``XDG_*`` folder are in it.
* ``run/``: ``XDG_RUNTIME_DIR``: the private session bus and the accessibility bus sockets.

Three process groups, each killed as a whole:

* the *session*: ``dbus-daemon`` and the services it activates (``at-spi-bus-launcher``, the
  dconf service) in a jail of their own like the file manager's (killing its ``bwrap`` kills
  everything in it): the sandbox and the runtime folder are all of the host they can write;
* the *file manager*: ``pcmanfm`` in a bubblewrap jail with no network, its own PID
  namespace, a read-only ``/usr`` and ``/etc``, an empty ``/tmp`` holding only this instance's
  X socket and runtime folder, and the sandbox as the only writable, visible user folder.
  Nothing else of the host (other instances' sandboxes, ``/root``, ``/work``) exists in it, so
  no path typed, no symlink followed and no drag can reach a file outside the sandbox;
* the *reader*: :mod:`._a11y` under Debian's Python, answering "what does the window show".
"""

from __future__ import annotations

import json
import logging
import os
import select
import subprocess
import sys
import time
from pathlib import Path

from synth.envs.files import _a11y
from synth.envs.files.xserver import SystemPackageMissingError, check_programs
from synth.pipeline.children import spawn

log = logging.getLogger(__name__)

#: Where the sandbox appears inside the jail (the same in every instance, so frames agree).
JAIL_HOME = "/home/user"
SYSTEM_PYTHON = "/usr/bin/python3"
AT_SPI_LAUNCHER = "/usr/libexec/at-spi-bus-launcher"

PCMANFM_CONF = """[config]
bm_open_method=0
[volume]
mount_on_startup=0
mount_removable=0
autorun=0
[ui]
always_show_tabs=0
max_tab_chars=32
win_width={w}
win_height={h}
maximized=1
splitter_pos=150
side_pane_mode=hidden
view_mode=list
show_hidden=0
sort=name;ascending;
show_statusbar=0
pathbar_mode_buttons=1
"""

LIBFM_CONF = """[config]
single_click=0
use_trash=1
confirm_del=0
confirm_trash=0
show_internal_volumes=0
si_unit=0
big_icon_size=48
small_icon_size=24
thumbnail_local=0
show_thumbnail=0
drop_default_action=move
quick_exec=0
defer_content_test=1
[places]
places_home=1
places_desktop=0
places_root=0
places_computer=0
places_trash=0
places_applications=0
places_network=0
places_unmounted=0
"""

GTK_SETTINGS = """[Settings]
gtk-cursor-blink=false
gtk-enable-animations=false
gtk-font-name=DejaVu Sans 11
gtk-recent-files-enabled=false
gtk-double-click-time={double_click_ms}
gtk-double-click-distance=5
"""

#: GTK's double-click time in the jail. FilesEnv keeps presses at different places at least
#: this far apart (see ``FilesEnv._apply``).
DOUBLE_CLICK_MS = 250


class FileManagerError(RuntimeError):
    """The file manager did not come up, or died again right after a restart."""


_JAIL_OK: bool | None = None


def check_jail() -> None:
    """Raise :class:`SystemPackageMissingError` if bubblewrap cannot build a jail here.

    Checked once per process (a few milliseconds): a container started without namespace
    support fails here with one clear line instead of at the first reset.
    """
    global _JAIL_OK
    if _JAIL_OK:
        return
    out = subprocess.run(["bwrap", "--ro-bind", "/", "/", "--unshare-pid", "--unshare-net",
                          "--", "true"], capture_output=True, text=True, timeout=30)
    _JAIL_OK = out.returncode == 0
    if not _JAIL_OK:
        raise SystemPackageMissingError(
            "FilesEnv runs the file manager in a bubblewrap jail, and `bwrap` cannot create "
            f"namespaces on this machine ({out.stderr.strip() or out.returncode}). Run as root "
            "or allow unprivileged user namespaces (sysctl kernel.unprivileged_userns_clone=1); "
            "in Docker, the container needs the default seccomp profile relaxed for unshare."
        )


def write_settings(home: Path, screen: tuple[int, int]) -> None:
    """Write pcmanfm's, libfm's and GTK's settings into the sandbox (hidden folders)."""
    w, h = screen
    files = {
        ".config/pcmanfm/default/pcmanfm.conf": PCMANFM_CONF.format(w=w, h=h),
        ".config/libfm/libfm.conf": LIBFM_CONF,
        ".config/gtk-3.0/settings.ini": GTK_SETTINGS.format(double_click_ms=DOUBLE_CLICK_MS),
    }
    for rel, text in files.items():
        p = home / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text)
    for rel in (".local/share/Trash", ".cache"):
        (home / rel).mkdir(parents=True, exist_ok=True)


def sandbox_env(folder: str, display: str) -> dict[str, str]:
    """The environment every process of the instance runs with (nothing inherited but PATH)."""
    run = os.path.join(folder, "run")
    return {
        "PATH": "/usr/bin:/bin",
        "LANG": "C.UTF-8",
        "DISPLAY": display,
        "HOME": JAIL_HOME,
        "USER": "user",
        "XDG_RUNTIME_DIR": run,
        "XDG_CONFIG_HOME": f"{JAIL_HOME}/.config",
        "XDG_DATA_HOME": f"{JAIL_HOME}/.local/share",
        "XDG_CACHE_HOME": f"{JAIL_HOME}/.cache",
        "XDG_STATE_HOME": f"{JAIL_HOME}/.local/state",
        "XDG_CONFIG_DIRS": "/etc/xdg",
        "XDG_DATA_DIRS": "/usr/share",
        "DBUS_SESSION_BUS_ADDRESS": f"unix:path={run}/bus",
        "GNOME_ACCESSIBILITY": "1",
        "GTK_MODULES": "gail:atk-bridge",
        "NO_AT_BRIDGE": "0",
        "GIO_USE_VFS": "local",
        "GVFS_DISABLE_FUSE": "1",
        "GDK_BACKEND": "x11",
    }


def _jail_args(folder: str, x_socket: str) -> list[str]:
    run = os.path.join(folder, "run")
    return [
        "bwrap", "--die-with-parent", "--new-session", "--unshare-pid", "--unshare-net",
        "--unshare-ipc", "--unshare-uts", "--hostname", "files",
        "--ro-bind", "/usr", "/usr", "--ro-bind", "/etc", "/etc",
        "--symlink", "usr/bin", "/bin", "--symlink", "usr/lib", "/lib",
        "--symlink", "usr/lib64", "/lib64", "--symlink", "usr/sbin", "/sbin",
        "--ro-bind-try", "/var/lib/dbus", "/var/lib/dbus",
        "--ro-bind-try", "/var/cache/fontconfig", "/var/cache/fontconfig",
        "--proc", "/proc", "--dev", "/dev", "--tmpfs", "/tmp",
        "--ro-bind", x_socket, x_socket,
        "--bind", run, run,
        "--bind", os.path.join(folder, "home"), JAIL_HOME,
        "--chdir", JAIL_HOME,
        # The jail's own root (where /home is) read-only too: nothing but the sandbox,
        # the runtime folder and the jail's empty /tmp can be written.
        "--remount-ro", "/",
    ]


class FileManager:
    """pcmanfm, its private session bus and its accessibility reader, for one instance.

    Args:
        folder: The instance folder (holds ``home/`` and ``run/``).
        display: The X display name (``":3"``).
        x_socket: The display's socket path, bound into the jail.
        launch_timeout_s: Longest wait for the window to appear in the accessibility tree.
        query_timeout_s: A reader answer slower than this counts as a hung file manager.
    """

    def __init__(self, folder: str, display: str, x_socket: str,
                 launch_timeout_s: float = 20.0, query_timeout_s: float = 3.0):
        check_programs()
        check_jail()
        self.folder = folder
        self.env = sandbox_env(folder, display)
        self.x_socket = x_socket
        self.launch_timeout_s = launch_timeout_s
        self.query_timeout_s = query_timeout_s
        run = Path(folder) / "run"
        run.mkdir(mode=0o700, exist_ok=True)
        self.session: subprocess.Popen | None = None
        self.proc: subprocess.Popen | None = None
        self.reader: subprocess.Popen | None = None
        self._spare: subprocess.Popen | None = None
        self.launches = 0

    # ------------------------------------------------------------------ processes

    def _start_session(self) -> None:
        run = os.path.join(self.folder, "run")
        # The accessibility bus launcher is D-Bus activated on first use (starting it by hand
        # races the activation), inside the session's PID namespace with the daemon.
        script = f"exec dbus-daemon --session --address=unix:path={run}/bus --nofork --nopidfile"
        log_file = open(os.path.join(run, "session.log"), "ab", buffering=0)
        # The file manager's jail: the bus and the services it activates (the accessibility bus, dconf)
        # can write the sandbox and the runtime folder and nothing else of the host.
        self.session = spawn(
            _jail_args(self.folder, self.x_socket) + ["--", "sh", "-c", script],
            env=self.env, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
            stderr=log_file, start_new_session=True,
        )
        log_file.close()  # the daemon holds its own descriptor
        deadline = time.monotonic() + self.launch_timeout_s
        while not os.path.exists(os.path.join(run, "bus")):
            if self.session.poll() is not None or time.monotonic() > deadline:
                raise FileManagerError("the instance's D-Bus session did not start")
            time.sleep(0.005)

    def launch(self, start: str) -> None:
        """Start pcmanfm on ``start`` (a path inside the jail) and wait for its window."""
        if self.session is None or self.session.poll() is not None:
            self._start_session()
        self.kill_manager()
        # The dead pcmanfm's single-instance socket: a new pcmanfm that finds it would try
        # to hand its folder over instead of opening a window.
        for stale in Path(self.folder, "run").glob("pcmanfm-socket*"):
            stale.unlink(missing_ok=True)
        # A fresh reader: the old one's AT-SPI cache still holds the dead window (and
        # telling it to forget measured slower than starting a new one).
        self._restart_reader()
        self.proc = spawn(
            _jail_args(self.folder, self.x_socket) + ["--", "pcmanfm", start],
            env=self.env, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL, start_new_session=True,
        )
        self.launches += 1
        deadline = time.monotonic() + self.launch_timeout_s
        last = None
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise FileManagerError(f"pcmanfm exited at start (status {self.proc.returncode})")
            last = self.view(timeout_s=self.query_timeout_s)
            if last.get("ok") and last.get("folder") == start:
                return
            time.sleep(0.01)
        try:
            tail = Path(self.folder, "run", "a11y.log").read_text()[-600:]
        except OSError:
            tail = ""
        raise FileManagerError(
            f"pcmanfm did not show {start} within {self.launch_timeout_s} s (last: {last}; "
            f"reader log: {tail!r}; session alive: {self.session.poll() is None})"
        )

    def view(self, timeout_s: float | None = None) -> dict:
        """What the window shows (see :mod:`._a11y`); ``{"ok": False, ...}`` on failure."""
        r = self.reader
        if r is None or r.poll() is not None:
            # The reader exits if the bus went away under it; a new one reconnects.
            self._restart_reader()
            return {"ok": False, "error": "accessibility reader restarted"}
        try:
            r.stdin.write('{"cmd": "view"}\n')
            r.stdin.flush()
        except OSError as exc:
            return {"ok": False, "error": f"reader: {exc}"}
        ready, _, _ = select.select([r.stdout], [], [], timeout_s or self.query_timeout_s)
        if not ready:
            # The reader is stuck on a call into a hung file manager: replace it.
            self._restart_reader()
            return {"ok": False, "error": "timeout", "timeout": True}
        line = r.stdout.readline()
        return json.loads(line) if line else {"ok": False, "error": "reader exited"}

    def _spawn_reader(self) -> subprocess.Popen:
        with open(os.path.join(self.folder, "run", "a11y.log"), "a") as log_file:
            return spawn(
                [SYSTEM_PYTHON, "-S", _a11y.__file__, self.folder],
                env={**self.env, "PYTHONPATH": "/usr/lib/python3/dist-packages"},
                stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=log_file,
                start_new_session=True, text=True, bufsize=1,
            )

    def _restart_reader(self) -> None:
        """Replace the reader by the spare one (started, its imports done, during the last
        episode), and start the next spare."""
        self._kill(self.reader)
        spare, self._spare = self._spare, None
        self.reader = spare if spare is not None and spare.poll() is None else self._spawn_reader()
        self._spare = self._spawn_reader()

    def alive(self) -> bool:
        """Whether pcmanfm's jail is running and pcmanfm in it is neither dead nor stopped."""
        if self.proc is None or self.proc.poll() is not None:
            return False
        pid = self.manager_pid()
        if pid is None:
            return False
        try:
            state = Path(f"/proc/{pid}/stat").read_bytes().rsplit(b")", 1)[-1].split()[0]
        except OSError:
            return False
        return state not in (b"Z", b"T", b"t", b"X")

    def manager_pid(self) -> int | None:
        """Host PID of the pcmanfm process inside the jail (for fault injection), or None."""
        if self.proc is None:
            return None
        todo, seen = [self.proc.pid], set()
        while todo:
            pid = todo.pop()
            seen.add(pid)
            try:
                comm = Path(f"/proc/{pid}/comm").read_text().strip()
                kids = Path(f"/proc/{pid}/task/{pid}/children").read_text().split()
            except OSError:
                continue
            if comm == "pcmanfm":
                return pid
            todo.extend(int(k) for k in kids if int(k) not in seen)
        return None

    @staticmethod
    def _kill(proc: subprocess.Popen | None) -> None:
        if proc is None:
            return
        if proc.poll() is None:
            try:
                os.killpg(proc.pid, 9)
            except (ProcessLookupError, PermissionError):
                proc.kill()
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            log.warning("FilesEnv: process %s did not exit after SIGKILL", proc.pid)
        for pipe in (proc.stdin, proc.stdout):
            if pipe is not None:
                try:
                    pipe.close()
                except OSError:
                    pass

    def kill_manager(self) -> None:
        """SIGKILL pcmanfm's jail (everything in its PID namespace dies with it).

        Returns only once pcmanfm itself is gone: a new pcmanfm started while the old one
        still holds its single-instance socket (in the runtime folder) would hand its folder
        to the old one and exit.
        """
        pid = self.manager_pid()
        self._kill(self.proc)
        self.proc = None
        if pid is not None:
            try:
                os.kill(pid, 9)
            except ProcessLookupError:
                pass
            deadline = time.monotonic() + 5
            while time.monotonic() < deadline and _running(pid):
                time.sleep(0.005)

    def close(self) -> None:
        """Kill the file manager, the reader and the session; wait for all of them."""
        self.kill_manager()
        self._kill(self.reader)
        self._kill(self._spare)
        self._kill(self.session)
        self.reader = self._spare = self.session = None


def _running(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_bytes().rsplit(b")", 1)[-1].split()[0]
    except OSError:
        return False
    return state not in (b"Z", b"X")


def instance_root() -> str | None:
    """Where instance folders go: ``/dev/shm`` when usable (a tmpfs: regenerating a sandbox
    tree there is several times faster than on an overlay file system), else the temp dir."""
    shm = "/dev/shm"
    return shm if os.path.isdir(shm) and os.access(shm, os.W_OK | os.X_OK) else None


def watchdog_command(folder: str) -> list[str]:
    """The watchdog (shared with BrowserEnv) that cleans the instance up if its owner dies."""
    from synth.envs.browser import _watchdog

    return [sys.executable, "-S", _watchdog.__file__, folder]
