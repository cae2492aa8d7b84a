"""The teacher's vector envs: SB3's ``DummyVecEnv``, stepped by one process or split over two.

:class:`ForkedVecEnv` is a ``DummyVecEnv`` whose upper half of sub-envs lives in a forked worker
process: at every vector step the worker steps its half while this process steps the lower half, on
the second core. Each sub-env is stepped, reset and seeded exactly as ``DummyVecEnv`` would (the
envs are made here and inherited by the worker; only the worker's copies of its half are used after
the fork), so a model trained on it sees the same observations, rewards, dones and infos, and ends
with the same parameters (tests/teacher/test_vec_env.py).

A checkpoint holds each sub-env's episode in progress as a few integers, in whichever process holds
the env (:mod:`synth.envs.replay`).
"""

from __future__ import annotations

import multiprocessing as mp
import time
import traceback
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import DummyVecEnv
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvStepReturn

from synth.pipeline.children import start_child, stop_child


def step_one(venv: DummyVecEnv, i: int, action) -> None:
    """Step sub-env ``i`` of ``venv`` as ``DummyVecEnv.step_wait`` does, into its buffers: the SB3 done
    flag and ``TimeLimit.truncated``, and at an episode's end the final observation in the info and
    the env reset (without a seed, continuing its own generator)."""
    obs, venv.buf_rews[i], terminated, truncated, venv.buf_infos[i] = venv.envs[i].step(action)
    venv.buf_dones[i] = terminated or truncated
    venv.buf_infos[i]["TimeLimit.truncated"] = truncated and not terminated
    if venv.buf_dones[i]:
        venv.buf_infos[i]["terminal_observation"] = obs
        obs, venv.reset_infos[i] = venv.envs[i].reset()
    venv._save_obs(i, obs)


def reset_one(venv: DummyVecEnv, i: int, seed, options) -> None:
    """Reset sub-env ``i`` of ``venv`` as ``DummyVecEnv.reset`` does (its seed and options, if any), into
    its buffers."""
    obs, venv.reset_infos[i] = venv.envs[i].reset(seed=seed, **({"options": options} if options else {}))
    venv._save_obs(i, obs)


def _serve(venv: ForkedVecEnv, conn) -> None:
    """The worker's loop (started by :func:`~synth.pipeline.children.start_child`, so it dies with the
    training process): steps, resets and routed calls on sub-envs ``split:`` of its copy of ``venv``."""
    venv._conn.close()  # the parent's end, inherited: held here, a dead parent would never read as EOF
    mine = range(venv.split, venv.num_envs)
    wait = _Waiter()
    try:
        while True:
            wait(conn)
            msg = conn.recv()
            if msg is None:
                break
            try:
                conn.send(("ok", _answer_request(venv, mine, *msg)))
            except Exception as exc:  # noqa: BLE001 - raised in the training process; this one goes on
                conn.send(("error", f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}"))
    except (EOFError, BrokenPipeError):  # the training process is gone
        pass
    finally:
        for i in mine:
            venv.envs[i].close()


def _answer_request(venv: ForkedVecEnv, mine: range, kind: str, args) -> Any:
    """The worker's answer to one request on its sub-envs ``mine``."""
    if kind == "step":
        for i, action in zip(mine, args):
            step_one(venv, i, action)
        return ([_obs_of(venv, i) for i in mine], venv.buf_rews[venv.split:].copy(),
                venv.buf_dones[venv.split:].copy(), venv.buf_infos[venv.split:], venv.reset_infos[venv.split:])
    if kind == "reset":
        for i, (seed, options) in zip(mine, args):
            reset_one(venv, i, seed, options)
        return [_obs_of(venv, i) for i in mine], venv.reset_infos[venv.split:]
    name, a, kw = args  # a routed DummyVecEnv method
    return getattr(DummyVecEnv, name)(venv, *a, **kw)


_DIED = "the teacher's env worker process died (see its output above)"

#: Seconds a process polls its pipe before it blocks on it: a blocked process takes ~0.1-0.3 ms to be
#: woken on this kind of VM, a third of a vector step, so both sides poll while steps come quickly.
SPIN_S = 0.002
#: Waits between two looks at whether polling has its core to itself (:class:`_Waiter`).
PROBE_WAITS = 256
#: Least CPU share of the polling time that counts as a core to itself: below it, another process
#: was waiting for the core the poll held, and the poll is switched off.
OWN_CORE = 0.9


class _Waiter:
    """Waits for a pipe: a bounded poll (:data:`SPIN_S`), then a blocking wait, with the poll switched
    off while it would burn a core another process needs.

    Polling pays only on a core with nothing else to run: there it saves the wake-up of a blocked
    process. Where another process wants the core, the poll takes its time and the poller is
    descheduled anyway. So the waiter counts the CPU time its polls got against their wall time:
    over :data:`PROBE_WAITS` waits below :data:`OWN_CORE` and it blocks at once for the next
    ``8 * PROBE_WAITS`` waits, then polls again for :data:`PROBE_WAITS` to see if the core is free.
    """

    def __init__(self):
        self.spin_s = SPIN_S
        self.waits = 0
        self.wall = self.cpu = 0.0

    def __call__(self, conn) -> None:
        """Return once ``conn`` has a message (or is closed)."""
        if self.spin_s and not conn.poll(0):
            t0, c0 = time.perf_counter(), time.thread_time()
            deadline = t0 + self.spin_s
            while not conn.poll(0):
                if time.perf_counter() > deadline:
                    break
            self.wall += time.perf_counter() - t0
            self.cpu += time.thread_time() - c0
        conn.poll(None)
        self.waits += 1
        if self.spin_s and self.waits >= PROBE_WAITS:
            if self.wall > 1e-3 and self.cpu < OWN_CORE * self.wall:
                self.spin_s = 0.0  # another process needed the core
            self.waits, self.wall, self.cpu = 0, 0.0, 0.0
        elif not self.spin_s and self.waits >= 8 * PROBE_WAITS:
            self.spin_s, self.waits = SPIN_S, 0  # look again


def _obs_of(venv: DummyVecEnv, i: int):
    """Sub-env ``i``'s observation as held in the buffers (a dict for dict spaces)."""
    if venv.keys == [None]:
        return venv.buf_obs[None][i].copy()
    return {k: venv.buf_obs[k][i].copy() for k in venv.keys}


class ForkedVecEnv(DummyVecEnv):
    """``DummyVecEnv`` over two processes: sub-envs ``split:`` (the upper half) are stepped by a forked
    worker at the same time as this process steps ``:split``.

    The same values as ``DummyVecEnv`` at every step, with one difference of contract: the info dicts
    are returned in a new list, not deep-copied (each sub-env's step makes new dicts, and the worker's
    arrive pickled). An error in the worker is raised here; a dead worker is a one-line error.

    Args:
        env_fns: Functions making the sub-envs, as for ``DummyVecEnv`` (at least two).
    """

    def __init__(self, env_fns: list[Callable[[], gym.Env]]):
        super().__init__(env_fns)
        if self.num_envs < 2:
            raise ValueError(f"ForkedVecEnv needs at least 2 envs to split over two processes, got {self.num_envs}")
        self.split = self.num_envs // 2
        ctx = mp.get_context("fork")
        self._conn, child = ctx.Pipe()
        self._waiter = _Waiter()
        self._proc = start_child(ctx, _serve, (self, child), "synth-teacher-envs")
        child.close()
        self._closed = False

    def _ask(self, kind: str, args) -> Any:
        """Send one request to the worker; its answer."""
        self._send(kind, args)
        return self._answer()

    def _send(self, kind: str, args) -> None:
        try:
            self._conn.send((kind, args))
        except (BrokenPipeError, ConnectionResetError):
            raise RuntimeError(_DIED) from None

    def _answer(self) -> Any:
        try:
            self._waiter(self._conn)
            status, value = self._conn.recv()
        except (EOFError, ConnectionResetError):
            raise RuntimeError(_DIED) from None
        if status == "error":
            raise RuntimeError(f"teacher env worker: {value}")
        return value

    def step_wait(self) -> VecEnvStepReturn:
        self._send("step", list(self.actions[self.split:]))
        try:
            for i in range(self.split):
                step_one(self, i, self.actions[i])
        finally:  # the worker's answer is read even if a step here raised: the next request gets its own
            obs, rews, dones, infos, reset_infos = self._answer()
        self._take_theirs(obs, reset_infos)
        self.buf_infos[self.split:] = infos
        self.buf_rews[self.split:], self.buf_dones[self.split:] = rews, dones
        return self._obs_from_buf(), np.copy(self.buf_rews), np.copy(self.buf_dones), list(self.buf_infos)

    def reset(self):
        theirs = [(self._seeds[i], self._options[i]) for i in range(self.split, self.num_envs)]
        self._send("reset", theirs)
        try:
            for i in range(self.split):
                reset_one(self, i, self._seeds[i], self._options[i])
        finally:
            obs, reset_infos = self._answer()
        self._take_theirs(obs, reset_infos)
        self._reset_seeds()
        self._reset_options()
        return self._obs_from_buf()

    def _take_theirs(self, obs: list, reset_infos: list) -> None:
        """The worker's sub-envs' observations and reset infos into this process's buffers."""
        for j, i in enumerate(range(self.split, self.num_envs)):
            self._save_obs(i, obs[j])
        self.reset_infos[self.split:] = reset_infos

    def _routed(self, name: str, args: tuple, kwargs: dict, indices: VecEnvIndices) -> list[Any]:
        """``DummyVecEnv.<name>`` over ``indices``, each env's part answered by the process holding it
        (all by this one before the fork: ``VecEnv.__init__`` reads ``render_mode`` so)."""
        if "_proc" not in self.__dict__:
            return getattr(DummyVecEnv, name)(self, *args, indices=indices, **kwargs)
        idx = list(self._get_indices(indices))
        own, theirs = [i for i in idx if i < self.split], [i for i in idx if i >= self.split]
        remote = iter(self._ask("call", (name, args, {**kwargs, "indices": theirs})) if theirs else ())
        local = iter(getattr(DummyVecEnv, name)(self, *args, indices=own, **kwargs) if own else ())
        return [next(remote) if i >= self.split else next(local) for i in idx]

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return self._routed("get_attr", (attr_name,), {}, indices)

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        idx = list(self._get_indices(indices))
        if any(i >= self.split for i in idx):
            self._ask("call", ("set_attr", (attr_name, value), {"indices": [i for i in idx if i >= self.split]}))
        DummyVecEnv.set_attr(self, attr_name, value, indices=[i for i in idx if i < self.split])

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        return self._routed("env_method", (method_name, *method_args), method_kwargs, indices)

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        return self._routed("env_is_wrapped", (wrapper_class,), {}, indices)

    def get_images(self) -> Sequence[np.ndarray | None]:
        if self.render_mode != "rgb_array":
            return super().get_images()  # SB3's warning and one None per env
        return self.env_method("render")

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        stop_child(self._proc, self._conn)
        for i in range(self.split):
            self.envs[i].close()
