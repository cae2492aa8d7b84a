"""Kill a BrowserEnv instance's Chromium when the process that owns it goes away.

Started by :class:`synth.envs.browser.chromium.Chromium` as ``python -S _watchdog.py PROFILE``
with a pipe on stdin whose other end only the env's process holds. Reading that pipe returns
EOF when the owner exits for any reason (``close()``, garbage collection, an exception,
SIGKILL), and the watchdog then SIGKILLs every process whose command line names the
instance's private profile folder, and removes the folder. Standard library only, run
without ``site`` so it starts in milliseconds.
"""

from __future__ import annotations

import os
import shutil
import signal
import sys
import time


def instance_pids(profile: str, exclude: tuple[int, ...] = ()) -> list[int]:
    """PIDs of live processes whose command line contains ``profile`` (but not ``exclude``)."""
    pids, me = [], (os.getpid(), *exclude)
    needle = profile.encode()
    for entry in os.listdir("/proc"):
        if not entry.isdigit() or int(entry) in me:
            continue
        try:
            with open(f"/proc/{entry}/cmdline", "rb") as fh:
                cmd = fh.read()
            with open(f"/proc/{entry}/stat", "rb") as fh:
                stat = fh.read()
        except OSError:
            continue
        # Zombies (state Z) are already dead; their parent reaps them.
        state = stat.rsplit(b")", 1)[-1].split()[0:1]
        if needle in cmd and state != [b"Z"]:
            pids.append(int(entry))
    return pids


def kill_instance(profile: str, exclude: tuple[int, ...] = (), rounds: int = 40) -> int:
    """SIGKILL the instance's processes until none is left; returns how many were killed."""
    killed = 0
    for _ in range(rounds):
        pids = instance_pids(profile, exclude)
        if not pids:
            break
        for pid in pids:
            try:
                os.kill(pid, signal.SIGKILL)
                killed += 1
            except ProcessLookupError:
                pass
        time.sleep(0.02)
    return killed


def main(argv: list[str]) -> int:
    profile = argv[1]
    try:
        sys.stdin.buffer.read()
    except (OSError, KeyboardInterrupt):
        pass
    kill_instance(profile)
    shutil.rmtree(profile, ignore_errors=True)
    return 0


if __name__ == "__main__":
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    sys.exit(main(sys.argv))
