"""Env stepping for the graph trainer: in-process, or in a forked worker that overlaps with inference.

Both steppers own the sub-environments and the episode-seed counter (every reset takes the next
seed, in the order the resets happen), and write into the same arrays: the trainer hands them the
actions of a group of envs (``send``), and reads the outcome back (``recv``). :class:`Stepper` steps
at ``send``; :class:`ForkedStepper` steps in a child process, so that while the child steps one
group of envs the trainer forwards the nets of the other group on the second core. The child
steps the groups in the order they were sent, so both give the same arrays, seeds and resets.

For a checkpoint both give each env's episode in progress as its seed and actions
(:meth:`Stepper.episode_states`, MiniGrid envs: :class:`~synth.teacher.vec_env.EpisodeReplay`) and
rebuild it on resume (:meth:`Stepper.restore_episodes`), the forked one in its child, which holds
the envs. The child is started and stopped with :mod:`synth.pipeline.children`'s helpers: it dies
with the trainer (even mid-step) and closes the run locks and the parent's pipe end it inherited, so
a SIGKILLed trainer leaves no child behind.
"""

from __future__ import annotations

import mmap
import multiprocessing as mp
import traceback
from collections.abc import Callable

import numpy as np

from synth.pipeline.children import start_child, stop_child
from synth.envs.replay import EpisodeReplay, replayable


class _Arrays:
    """The step arrays, over anonymous shared memory (seen by a forked child as well). ``success``: at an
    episode's last step, the env's ``info["is_success"]`` (its family's rule, :class:`~synth.envs.families.
    SuccessInfo`) as 1 or 0, or -1 where the env reports none."""

    def __init__(self, n_envs: int, shape: tuple[int, ...], dtype):
        specs = {"actions": ((n_envs,), np.int64), "next_obs": ((n_envs, *shape), dtype),
                 "reset_obs": ((n_envs, *shape), dtype), "rewards": ((n_envs,), np.float64),
                 "terminated": ((n_envs,), np.bool_), "truncated": ((n_envs,), np.bool_),
                 "success": ((n_envs,), np.int8)}
        sizes = {k: int(np.prod(s)) * np.dtype(d).itemsize for k, (s, d) in specs.items()}
        self._mem = mmap.mmap(-1, max(1, sum(-(-n // 64) * 64 for n in sizes.values())))
        offset = 0
        for name, (s, d) in specs.items():
            setattr(self, name, np.ndarray(s, d, buffer=self._mem, offset=offset))
            offset += -(-sizes[name] // 64) * 64


class Stepper:
    """Steps the envs in this process, when the actions are sent."""

    def __init__(self, env_fn: Callable[[int], object], n_envs: int, episode_seed: int):
        self.envs = [_recorded(env_fn(i)) for i in range(n_envs)]
        space = self.envs[0].observation_space
        self.arrays = _Arrays(n_envs, space.shape, space.dtype)
        self.episode_seed = episode_seed

    def _reset(self, i: int) -> None:
        self.episode_seed += 1
        self.arrays.reset_obs[i] = self.envs[i].reset(seed=self.episode_seed)[0]

    def _step(self, lo: int, hi: int) -> None:
        a = self.arrays
        for i in range(lo, hi):
            a.next_obs[i], a.rewards[i], a.terminated[i], a.truncated[i], info = self.envs[i].step(int(a.actions[i]))
            if a.terminated[i] or a.truncated[i]:
                a.success[i] = int(bool(info["is_success"])) if "is_success" in info else -1
                self._reset(i)

    def reset_all(self) -> np.ndarray:
        """Reset every env (in order); their first observations."""
        for i in range(len(self.envs)):
            self._reset(i)
        return self.arrays.reset_obs.copy()

    def send(self, lo: int, hi: int, actions: np.ndarray) -> None:
        """Step envs ``lo:hi`` with ``actions``; an env whose episode ends is reset at once
        (``reset_obs``), its final observation left in ``next_obs``."""
        self.arrays.actions[lo:hi] = actions
        self._step(lo, hi)

    def recv(self, lo: int, hi: int) -> _Arrays:
        """Wait for the step of envs ``lo:hi`` sent last; the arrays holding its outcome."""
        return self.arrays

    def set_episode_seed(self, seed: int) -> None:
        self.episode_seed = seed

    def episode_states(self) -> list[dict] | None:
        """Each env's episode in progress as plain values (:meth:`EpisodeReplay.episode_state`), or None
        unless every env can be replayed (a resumed run then starts new episodes)."""
        states = [env.episode_state() if isinstance(env, EpisodeReplay) else None for env in self.envs]
        return None if any(s is None for s in states) else states

    def restore_episodes(self, states: list[dict]) -> np.ndarray:
        """Rebuild each env's episode from ``states`` (:meth:`episode_states`); their observations."""
        if len(states) != len(self.envs):
            raise RuntimeError(f"checkpoint holds {len(states)} env states for {len(self.envs)} envs")
        for i, (env, state) in enumerate(zip(self.envs, states)):
            self.arrays.reset_obs[i] = env.restore_episode(state)
        return self.arrays.reset_obs.copy()

    def close(self) -> None:
        for env in self.envs:
            env.close()


def _recorded(env):
    """``env`` wrapped in :class:`EpisodeReplay` where a replay rebuilds it exactly (MiniGrid)."""
    return EpisodeReplay(env) if replayable(env) else env


def _child(stepper: ForkedStepper, conn) -> None:
    """The child's loop (started by :func:`~synth.pipeline.children.start_child`, so it dies with the
    trainer): the in-process :class:`Stepper`'s methods on the inherited envs."""
    stepper._conn.close()  # the parent's end, inherited: held here, a dead parent would never read as EOF
    try:
        while True:
            msg = conn.recv()
            if msg is None:
                break
            kind, *args = msg
            value = None
            if kind == "step":
                Stepper._step(stepper, *args)
            elif kind == "reset":
                Stepper.reset_all(stepper)
            elif kind == "seed":
                stepper.episode_seed = args[0]
            elif kind == "states":
                value = Stepper.episode_states(stepper)
            elif kind == "restore":
                Stepper.restore_episodes(stepper, args[0])
            conn.send(("ok", (stepper.episode_seed, value)))
    except (EOFError, BrokenPipeError):  # the trainer is gone
        pass
    except BaseException as exc:  # noqa: BLE001 - reported to the trainer, which raises it
        conn.send(("error", f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}"))
    finally:
        for env in stepper.envs:
            env.close()


class ForkedStepper(Stepper):
    """Steps the envs in a forked child process; ``recv`` waits for it.

    The envs are made here and inherited by the child (``fork``), which steps them; the trainer
    keeps only its own copies' observation space. A failing env raises its error at ``recv``."""

    def __init__(self, env_fn: Callable[[int], object], n_envs: int, episode_seed: int):
        super().__init__(env_fn, n_envs, episode_seed)
        ctx = mp.get_context("fork")
        self._conn, child = ctx.Pipe()
        self._proc = start_child(ctx, _child, (self, child), "synth-env-stepper")
        child.close()
        self._sent = 0

    def _ask(self, *msg) -> None:
        self._conn.send(msg)
        self._sent += 1

    def _wait(self) -> None:
        while self._sent:
            self._wait_one()

    def reset_all(self) -> np.ndarray:
        self._wait()
        self._ask("reset")
        self._wait()
        return self.arrays.reset_obs.copy()

    def send(self, lo: int, hi: int, actions: np.ndarray) -> None:
        self.arrays.actions[lo:hi] = actions
        self._ask("step", lo, hi)

    def recv(self, lo: int, hi: int) -> _Arrays:
        # messages are answered in order: waiting for one waits for every earlier one
        self._wait_one()
        return self.arrays

    def _wait_one(self):
        """Read the oldest answer; its value (None for most requests)."""
        try:
            status, value = self._conn.recv()
        except (EOFError, ConnectionResetError):
            raise RuntimeError("the env stepper process died (see its output above)") from None
        self._sent -= 1
        if status == "error":
            raise RuntimeError(f"env stepper: {value}")
        self.episode_seed, value = value
        return value

    def _request(self, *msg):
        """Send one request once every earlier one is answered; its answer's value."""
        self._wait()
        self._ask(*msg)
        return self._wait_one()

    def set_episode_seed(self, seed: int) -> None:
        self._request("seed", seed)

    def episode_states(self) -> list[dict] | None:
        return self._request("states")

    def restore_episodes(self, states: list[dict]) -> np.ndarray:
        if len(states) != len(self.envs):
            raise RuntimeError(f"checkpoint holds {len(states)} env states for {len(self.envs)} envs")
        self._request("restore", states)
        return self.arrays.reset_obs.copy()

    def close(self) -> None:
        stop_child(self._proc, self._conn)
        for env in self.envs:
            env.close()


def make_stepper(env_fn: Callable[[int], object], n_envs: int, episode_seed: int, workers: int) -> Stepper:
    """A :class:`ForkedStepper` when ``workers`` is 1, else (0) a :class:`Stepper`."""
    return (ForkedStepper if workers else Stepper)(env_fn, n_envs, episode_seed)
