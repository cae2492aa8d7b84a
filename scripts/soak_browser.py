"""Soak BrowserEnv: N instances in an AsyncVectorEnv, random actions, random Chromium kills.

    nice -n 10 python scripts/soak_browser.py --minutes 30 --out reports/browser/soak.json

Runs ``--instances`` BrowserEnv instances (zoomed 96 x 96, relative actions, explore task on
the generated web; the last one starts on a local page that tries to reach the internet:
an image, a script, fetches, a WebSocket and a link to foreign hosts) with uniformly random
actions for ``--minutes``, and every ``--kill-every`` seconds (on average) SIGKILLs one random
process of one random instance's Chromium (the browser, a renderer, the GPU or a utility
process). It reports:

* ``steps`` (all instances) and ``restarts`` (the envs' own count of browser restarts);
* ``hangs``: vector steps that took longer than ``step_timeout_s`` (the step deadline), and
  the longest step;
* ``leaked_processes``: processes started by this soak still alive after ``close()`` (found
  by an environment variable every child inherits, and for Chromium's helpers, which
  overwrite theirs, by the soak's label in their profile folder's name), and profile folders
  left behind;
* ``escaped``: sockets of the instances' Chromium processes connected to anything but
  loopback (sampled every few seconds from ``/proc``), next to ``blocked_requests``, the
  requests the env refused (they never left the machine);
* ``fatal``: errors the env did not recover from (the vector env is rebuilt after one).

The summary (JSON, with ``<out>.provenance.json`` beside it) is written at the end and every
minute while it runs.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import shutil
import signal
import sys
import tempfile
import time
import uuid
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))

TAG = "SYNTH_SOAK_TAG"

LEAKY_PAGE = """<!doctype html><html><head><title>leaky</title>
<link rel="stylesheet" href="https://fonts.example.com/x.css">
<script src="http://cdn.example.net/lib.js"></script>
<style>body{margin:0;font:18px sans-serif} a,button{display:block;margin:24px;font-size:28px}</style>
</head><body>
<img src="http://1.1.1.1/pixel.png" width="10" height="10">
<a href="http://example.org/">an external link</a>
<a href="second.html">a local page</a>
<button onclick="fetch('http://8.8.8.8/').catch(()=>0); try{new WebSocket('ws://9.9.9.9:80/')}catch(e){}">
phone home</button>
<a href="https://example.com/secure">a TLS link</a>
<p>Some text to select. Another sentence here. And a third one.</p>
<div style="height:2000px"></div>
<script>setInterval(() => fetch('http://203.0.113.7/beacon', {mode: 'no-cors'}).catch(() => 0), 3000);</script>
</body></html>"""


def _tagged_pids(tag_value: str, profile_prefix: str) -> list[int]:
    """Live processes (not this one) this soak started.

    Its Python workers, Playwright drivers and watchdogs carry the soak's tag in their
    environment; Chromium's helpers overwrite theirs with their command line, which names
    the instance's profile folder, whose name carries the soak's label.
    """
    needle = f"{TAG}={tag_value}".encode()
    out = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit() or int(entry) == os.getpid():
            continue
        try:
            with open(f"/proc/{entry}/environ", "rb") as fh:
                env = fh.read()
            with open(f"/proc/{entry}/cmdline", "rb") as fh:
                cmd = fh.read()
            with open(f"/proc/{entry}/stat", "rb") as fh:
                state = fh.read().rsplit(b")", 1)[-1].split()[0]
        except (OSError, IndexError):
            continue
        if state != b"Z" and (needle in env.split(b"\0") or profile_prefix.encode() in cmd):
            out.append(int(entry))
    return out


def _kind(pid: int) -> str:
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as fh:
            # Chromium's helpers rewrite their command line into one space-joined string.
            cmd = fh.read().replace(b"\0", b" ").split()
    except OSError:
        return "gone"
    for arg in cmd:
        if arg.startswith(b"--type="):
            kind = arg.split(b"=", 1)[1].decode()
            if kind == "utility":
                sub = [a for a in cmd if a.startswith(b"--utility-sub-type=")]
                if sub:
                    return "utility:" + sub[0].split(b"=", 1)[1].decode().split(".")[-1]
            return kind
    return "browser"


def _chromium_pids(profile: str) -> list[int]:
    from synth.envs.browser._watchdog import instance_pids

    out = []
    for pid in instance_pids(profile):
        try:
            with open(f"/proc/{pid}/cmdline", "rb") as fh:
                if b"_watchdog.py" in fh.read():
                    continue
        except OSError:
            continue
        out.append(pid)
    return out


def _sockets() -> dict[str, tuple[str, str]]:
    """inode -> (protocol, remote address) of every TCP/UDP socket of the machine."""
    out = {}
    for proto in ("tcp", "tcp6", "udp", "udp6"):
        try:
            lines = Path(f"/proc/net/{proto}").read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            parts = line.split()
            if len(parts) > 9:
                out[parts[9]] = (proto, parts[2])
    return out


def _is_local(hex_addr: str) -> bool:
    host = hex_addr.split(":")[0]
    if set(host) == {"0"}:
        return True  # unconnected (listening, or a UDP socket with no peer)
    if len(host) == 8:  # IPv4, little-endian hex
        return host.endswith("7F")  # 127.x.x.x
    return host in ("00000000000000000000000001000000",) or host.startswith(
        "0000000000000000FFFF0000"
    ) and host.endswith("7F")


def _escapes(pids: list[int]) -> list[str]:
    socks = _sockets()
    found = []
    for pid in pids:
        try:
            fds = os.listdir(f"/proc/{pid}/fd")
        except OSError:
            continue
        for fd in fds:
            try:
                target = os.readlink(f"/proc/{pid}/fd/{fd}")
            except OSError:
                continue
            if target.startswith("socket:["):
                inode = target[8:-1]
                if inode in socks and not _is_local(socks[inode][1]):
                    found.append(f"pid {pid} {socks[inode][0]} {socks[inode][1]}")
    return found


def make_venv(n: int, leaky: Path, timeout: float):
    import gymnasium as gym
    from gymnasium.vector import AsyncVectorEnv

    import synth.envs  # noqa: F401

    def factory(i):
        def make():
            kw = {"observation_mode": "zoomed", "step_timeout_s": timeout, "max_steps": 200}
            if i == n - 1:
                kw["start_url"] = str(leaky)
            return gym.make("BrowserEnv-v0", **kw)

        return make

    return AsyncVectorEnv([factory(i) for i in range(n)])


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--minutes", type=float, default=30.0)
    p.add_argument("--instances", type=int, default=4)
    p.add_argument("--kill-every", type=float, default=20.0, help="mean seconds between kills")
    p.add_argument("--step-timeout", type=float, default=10.0)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, default=Path("reports/browser/soak.json"))
    args = p.parse_args(argv)
    from _provenance import write_beside
    from synth.pipeline.store import provenance

    record = provenance()
    from synth.envs.browser.chromium import LABEL_VARIABLE, profile_prefix

    tag_value = uuid.uuid4().hex
    os.environ[TAG] = tag_value  # every process started from here on inherits it
    os.environ[LABEL_VARIABLE] = "soak" + tag_value[:10]  # in every profile folder's name
    prefix = profile_prefix()
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    site = Path(tempfile.mkdtemp(prefix="synth-soak-site-"))
    (site / "index.html").write_text(LEAKY_PAGE)
    (site / "second.html").write_text("<!doctype html><a href='index.html'>back</a><p>Second.</p>")
    rng = random.Random(args.seed)
    n = args.instances
    stats = {
        "minutes_planned": args.minutes, "instances": n, "kill_every_s": args.kill_every,
        "step_timeout_s": args.step_timeout, "steps": 0, "vector_steps": 0, "restarts": 0,
        "restart_warnings": 0, "deadline_restarts": 0, "kills": 0, "kills_by_kind": {},
        "hangs": 0, "max_step_s": 0.0, "p99_step_s": 0.0, "median_step_s": 0.0,
        "blocked_requests": 0, "escaped": 0, "escaped_samples": [], "escape_checks": 0,
        "fatal": 0, "fatal_errors": [], "leaked_processes": None, "profiles_left": None,
        "timeline": [],
    }
    step_times: list[float] = []
    t_start = time.monotonic()
    deadline = t_start + args.minutes * 60
    profiles_all: set[str] = set()
    restarts_done = 0  # restarts of vector envs already closed (after a fatal error)

    def write(final=False):
        if step_times:
            st = np.array(step_times)
            stats["median_step_s"] = float(np.median(st))
            stats["p99_step_s"] = float(np.percentile(st, 99))
        stats["wall_s"] = time.monotonic() - t_start
        stats["steps_per_s"] = stats["steps"] / max(stats["wall_s"], 1e-9)
        stats["finished"] = final
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(stats, indent=2))
        rec = dict(record)
        rec["written"] = time.strftime("%Y-%m-%dT%H:%M:%S%z")
        rec["uptime_at_write"] = Path("/proc/loadavg").read_text().strip()
        write_beside(args.out, rec)

    while time.monotonic() < deadline:
        venv = make_venv(n, site, args.step_timeout)
        try:
            venv.reset(seed=[args.seed * 100 + i for i in range(n)])
            venv.action_space.seed(args.seed)
            profiles = list(venv.get_attr("profile_dir"))
            profiles_all.update(profiles)
            last_blocked = [0] * n
            last_restarts = [0] * n
            next_kill = time.monotonic() + rng.expovariate(1 / args.kill_every)
            next_check = time.monotonic() + 5
            next_write = time.monotonic() + 60
            while time.monotonic() < deadline:
                t = time.monotonic()
                _, _, _, _, infos = venv.step(venv.action_space.sample())
                dt = time.monotonic() - t
                step_times.append(dt)
                stats["vector_steps"] += 1
                stats["steps"] += n
                stats["max_step_s"] = max(stats["max_step_s"], dt)
                if dt > args.step_timeout:
                    stats["hangs"] += 1
                for i in range(n):
                    w = str(infos["warning"][i])
                    if w:
                        stats["restart_warnings"] += w.count("browser restarted")
                        stats["deadline_restarts"] += w.count("exceeded step_timeout_s")
                    b = int(infos["blocked_requests"][i])
                    stats["blocked_requests"] += b - last_blocked[i] if b >= last_blocked[i] else b
                    last_blocked[i] = b
                    last_restarts[i] = max(last_restarts[i], int(infos["restarts"][i]))
                stats["restarts"] = restarts_done + sum(last_restarts)
                now = time.monotonic()
                if now >= next_kill:
                    i = rng.randrange(n)
                    pids = _chromium_pids(profiles[i])
                    if pids:
                        pid = rng.choice(pids)
                        kind = _kind(pid)
                        try:
                            os.kill(pid, signal.SIGKILL)
                            stats["kills"] += 1
                            stats["kills_by_kind"][kind] = stats["kills_by_kind"].get(kind, 0) + 1
                        except ProcessLookupError:
                            pass
                    next_kill = now + rng.expovariate(1 / args.kill_every)
                if now >= next_check:
                    pids = [q for prof in profiles for q in _chromium_pids(prof)]
                    esc = _escapes(pids)
                    stats["escape_checks"] += 1
                    if esc:
                        stats["escaped"] += len(esc)
                        stats["escaped_samples"] = (stats["escaped_samples"] + esc)[-20:]
                    next_check = now + 5
                if now >= next_write:
                    stats["timeline"].append({
                        "minute": round((now - t_start) / 60, 2), "steps": stats["steps"],
                        "restarts": stats["restarts"], "kills": stats["kills"],
                        "hangs": stats["hangs"], "load": Path("/proc/loadavg").read_text().split()[0],
                    })
                    write()
                    print(json.dumps(stats["timeline"][-1]), flush=True)
                    next_write = now + 60
        except Exception as exc:  # the env gave up: count it, rebuild, go on
            stats["fatal"] += 1
            stats["fatal_errors"].append(f"{type(exc).__name__}: {str(exc).splitlines()[0][:300]}")
            print("fatal:", stats["fatal_errors"][-1], flush=True)
            restarts_done = stats["restarts"]
        finally:
            try:
                venv.close(terminate=True)
            except Exception as exc:
                stats["fatal_errors"].append(f"close: {type(exc).__name__}: {exc}")
    # After close: nothing started by the soak may be left.
    end = time.monotonic() + 15
    while _tagged_pids(tag_value, prefix) and time.monotonic() < end:
        time.sleep(0.2)
    leaked = _tagged_pids(tag_value, prefix)
    stats["leaked_processes"] = len(leaked)
    stats["leaked_kinds"] = sorted({_kind(q) for q in leaked})
    stats["profiles_left"] = sum(os.path.exists(p) for p in profiles_all)
    shutil.rmtree(site, ignore_errors=True)
    write(final=True)
    summary = {k: v for k, v in stats.items() if k not in ("timeline", "escaped_samples")}
    print(json.dumps(summary, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
