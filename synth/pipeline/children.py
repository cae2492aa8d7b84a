"""The child processes synth starts, and how each side behaves at the ends (crash-only).

Every child a stage run starts goes through these helpers, so that however its owner ends
(returns, raises, Ctrl-C, SIGTERM, SIGKILL, ``os._exit``) no child is left running:

- a forked Python worker (the teacher's env worker, the fine-tuner's env stepper) is started with
  :func:`start_child`, which runs :func:`become_child` first in the child: it dies with its owner
  (``PR_SET_PDEATHSIG``: the kernel sends it SIGKILL when the owner ends, even while it is stuck in
  an env's step), closes the run locks it inherited, ignores Ctrl-C (the terminal sends it to the
  whole process group: the owner handles it and stops the child) and takes SIGTERM's default;
  :func:`stop_child` stops it;
- an executed program (Xvfb, the file manager's jail, its session bus) is started with
  :func:`spawn`: in a session of its own (a Ctrl-C at the terminal does not reach it), with no
  descriptor but its standard streams and those it is given, and killed by the kernel when its
  owner ends (``setpriv --pdeathsig``) unless it is a watchdog, which must outlive the owner to
  sweep up after it (:mod:`synth.envs.browser._watchdog`);
- the scheduler's worker processes are stopped with :func:`kill_tree` once they had their chance
  to unwind: a worker and whatever it started, never an unbounded wait.

:func:`process_tree` and :func:`running` let a test (or a caller) see what is left.

Part of the runner machinery (outside the cache keys): how a stage's children are started and
stopped changes no artifact.
"""

from __future__ import annotations

import ctypes
import os
import shutil
import signal
import subprocess
import time
from collections.abc import Callable, Sequence

PR_SET_PDEATHSIG = 1
_libc = None


def die_with_parent(parent: int | None, sig: int = signal.SIGKILL) -> None:
    """Have the kernel send ``sig`` to this process when the thread that started it ends; exit at
    once if ``parent`` (the owner's pid, read before the fork) is already gone (it may die before
    this line runs, and then no signal would ever come)."""
    global _libc
    try:
        if _libc is None:
            _libc = ctypes.CDLL(None, use_errno=True)
        _libc.prctl(PR_SET_PDEATHSIG, int(sig), 0, 0, 0)
    except (OSError, AttributeError):  # not Linux: the pipe's EOF still ends the child
        return
    if parent is not None and os.getppid() != parent:
        os._exit(128 + int(sig))


def become_child(parent: int | None = None) -> None:
    """What a forked worker does first: die with ``parent`` (:func:`die_with_parent`), close the run
    locks it inherited (:func:`close_inherited_locks`), ignore Ctrl-C (the terminal sends it to the
    whole process group: the parent handles it and stops the child) and take SIGTERM's default (die),
    not the parent's handler."""
    die_with_parent(parent)
    close_inherited_locks()
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _child_main(parent: int, target: Callable, args: tuple) -> None:
    become_child(parent)
    target(*args)


def start_child(ctx, target: Callable, args: tuple, name: str):
    """Fork (``ctx``, a ``fork`` multiprocessing context) and start a worker running ``target(*args)``
    after :func:`become_child`; the started ``Process``.

    Daemonic unless this process is itself a daemon (which may not have children that are): a
    normal exit of the owner then terminates it too, and in every other case it dies with the owner.
    """
    import multiprocessing as mp

    proc = ctx.Process(target=_child_main, args=(os.getpid(), target, args), name=name,
                       daemon=not mp.current_process().daemon)
    proc.start()
    return proc


def close_inherited_locks() -> None:
    """Close the run lock files a forked child inherited from its parent (call it first thing in the
    child): a child holding its parent's ``flock`` would make a killed run look running until the child
    is gone."""
    from synth.pipeline.store import LOCK_PREFIX

    for fd in os.listdir("/proc/self/fd"):
        try:
            if os.path.basename(os.readlink(f"/proc/self/fd/{fd}")).startswith(LOCK_PREFIX):
                os.close(int(fd))
        except OSError:
            pass


def stop_child(proc, conn, timeout_s: float = 5.0) -> None:
    """Stop a child serving requests on ``conn`` (a ``multiprocessing`` pipe end): ask it to finish
    (``None``), wait up to ``timeout_s``, kill it if it is still there, and close the pipe."""
    if proc.is_alive():
        try:
            conn.send(None)
        except (BrokenPipeError, OSError):
            pass
        proc.join(timeout=timeout_s)
        if proc.is_alive():
            proc.kill()
            proc.join()
    conn.close()


def spawn(cmd: Sequence[str], *, die_with_owner: bool = True, **kwargs) -> subprocess.Popen:
    """``subprocess.Popen(cmd)`` for a program a stage or an env runs: in a new session (a Ctrl-C at
    the terminal is the owner's to handle), no inherited descriptor but ``pass_fds``, and, with
    ``die_with_owner``, SIGKILLed by the kernel when the owner ends (``setpriv --pdeathsig KILL``,
    which then executes ``cmd``: the program's command line is its own). Other arguments go to
    ``Popen``.

    A watchdog, which must outlive its owner, is spawned with ``die_with_owner=False``.
    """
    kwargs.setdefault("start_new_session", True)
    kwargs.setdefault("close_fds", True)
    cmd = list(cmd)
    if die_with_owner and _SETPRIV:
        cmd = [_SETPRIV, "--pdeathsig", "KILL", "--", *cmd]
    return subprocess.Popen(cmd, **kwargs)


_SETPRIV = shutil.which("setpriv", path="/usr/bin:/bin")


# ----------------------------------------------------------------------------- what is left


def _stat(pid: int) -> tuple[int, int, bytes] | None:
    """``(parent pid, start time, state)`` of ``pid`` from ``/proc``, or None if it is gone."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as fh:
            fields = fh.read().rsplit(b")", 1)[-1].split()
    except OSError:
        return None
    return int(fields[1]), int(fields[19]), fields[0]


def process_tree(pid: int) -> dict[int, int]:
    """``pid`` and every live descendant of it: pid -> start time (which tells a reused pid apart)."""
    parents: dict[int, list[int]] = {}
    starts: dict[int, int] = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            st = _stat(int(entry))
            if st is not None and st[2] not in (b"Z", b"X"):
                parents.setdefault(st[0], []).append(int(entry))
                starts[int(entry)] = st[1]
    tree, todo = {}, [pid]
    while todo:
        p = todo.pop()
        if p in starts and p not in tree:
            tree[p] = starts[p]
            todo.extend(parents.get(p, ()))
    return tree


def running(tree: dict[int, int]) -> list[int]:
    """The processes of ``tree`` (:func:`process_tree`) still running (zombies count as ended)."""
    left = []
    for pid, start in tree.items():
        st = _stat(pid)
        if st is not None and st[1] == start and st[2] not in (b"Z", b"X"):
            left.append(pid)
    return sorted(left)


def kill_tree(pid: int, sig: int = signal.SIGKILL) -> int:
    """Send ``sig`` to ``pid`` and every descendant of it (children first found, then signalled, so
    none is missed as they are reparented); how many were signalled."""
    tree = process_tree(pid)
    for p in tree:
        try:
            os.kill(p, sig)
        except (ProcessLookupError, PermissionError):
            pass
    return len(tree)


def wait_gone(tree: dict[int, int], timeout_s: float) -> list[int]:
    """Wait until no process of ``tree`` runs, or ``timeout_s``; those still running."""
    end = time.monotonic() + timeout_s
    while (left := running(tree)) and time.monotonic() < end:
        time.sleep(0.05)
    return left
