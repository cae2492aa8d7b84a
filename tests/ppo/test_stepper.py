"""The forked env stepper's child ends with its trainer: after a SIGKILL (a killed run) and on Ctrl-C."""

from __future__ import annotations

import os
import select
import signal
import subprocess
import sys

import numpy as np
import pytest

from synth.ppo.stepper import ForkedStepper, Stepper
from synth.envs.makers import make_task_env
from tests.conftest import kill_owner_of_stuck_child

STEP_UNTIL_INTERRUPTED = """
import signal
# as in a terminal: a test run in the background (nohup, a shell's `&`) inherits SIGINT ignored
signal.signal(signal.SIGINT, signal.default_int_handler)
import numpy as np
import pytest
from synth.ppo.stepper import ForkedStepper
from synth.envs.makers import make_task_env
stepper = ForkedStepper(lambda i: make_task_env("Empty-5x5", None), 2, 0)
stepper.reset_all()
try:
    print(stepper._proc.pid, flush=True)  # in the try: a Ctrl-C sent once this line is read is caught
    while True:
        stepper.send(0, 2, np.zeros(2, dtype=np.int64))
        stepper.recv(0, 2)
except KeyboardInterrupt:
    stepper.close()
    print("stepper exit code", stepper._proc.exitcode, flush=True)
"""


def _stepping() -> tuple[subprocess.Popen, int]:
    proc = subprocess.Popen([sys.executable, "-W", "ignore", "-c", STEP_UNTIL_INTERRUPTED], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True)
    return proc, int(proc.stdout.readline())


def test_the_stepper_child_exits_when_its_trainer_is_killed():
    """A SIGKILLed trainer leaves no stepper child asleep on its pipe (issue #24): the child reads EOF."""
    proc, child = _stepping()
    watch = os.pidfd_open(child)  # readable once the child has ended, whoever reaps it
    try:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        ended, _, _ = select.select([watch], [], [], 120)  # the bound only ends a failing test
        assert ended, "the stepper child outlived its trainer"
    finally:
        os.close(watch)
        try:
            os.killpg(proc.pid, signal.SIGKILL)  # nothing left running if the test fails
        except ProcessLookupError:
            pass


def test_ctrl_c_stops_the_stepper_child_quietly_through_its_trainer():
    """Ctrl-C reaches the whole process group: the child ignores it, the trainer stops it."""
    proc, _ = _stepping()
    try:
        os.killpg(proc.pid, signal.SIGINT)
        out, _ = proc.communicate()
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 0 and "Traceback" not in out, out
    assert out.strip().splitlines()[-1] == "stepper exit code 0"


def _current(stepper, n: int) -> np.ndarray:
    """Each env's observation now: the reset one where the last step ended its episode."""
    out = stepper.recv(0, n)
    return np.where((out.terminated | out.truncated)[:, None, None, None], out.reset_obs, out.next_obs)


def test_both_steppers_checkpoint_and_rebuild_episodes_in_flight():
    """Each env's episode as its seed and actions, rebuilt in the process holding the env (the forked
    stepper's child): the same observations now, and the same steps after."""
    env_fn = lambda i: make_task_env("KeyCorridorS3R1", 40)  # noqa: E731
    actions = np.random.default_rng(0).integers(0, 7, size=(50, 3))
    for cls in (Stepper, ForkedStepper):
        original, copy = cls(env_fn, 3, 100), cls(env_fn, 3, 500)
        try:
            original.reset_all()
            for a in actions[:45]:
                original.send(0, 3, a)
                now = _current(original, 3)
            states = original.episode_states()
            assert states is not None and all(s["seed"] > 100 and s["actions"] for s in states)
            copy.reset_all()
            np.testing.assert_array_equal(copy.restore_episodes(states), now)
            copy.set_episode_seed(original.episode_seed)  # as a checkpoint's load does
            for a in actions[45:]:
                for s in (original, copy):
                    s.send(0, 3, a)
                np.testing.assert_array_equal(_current(original, 3), _current(copy, 3))
        finally:
            original.close()
            copy.close()


STUCK_IN_A_STEP = """
import os, time
import gymnasium as gym
import numpy as np
import pytest
from synth.ppo.stepper import ForkedStepper
from synth.envs.makers import make_task_env
OWNER = os.getpid()
class Stuck(gym.Wrapper):  # a step that never returns, in the stepper child only
    def step(self, action):
        if os.getpid() != OWNER:
            print("stuck", flush=True)
            time.sleep(3600)
        return self.env.step(action)
stepper = ForkedStepper(lambda i: Stuck(make_task_env("Empty-5x5", None)), 2, 0)
stepper.reset_all()
stepper.send(0, 2, np.zeros(2, dtype=np.int64))
stepper.recv(0, 2)
"""


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM], ids=["sigkill", "sigterm"])
def test_a_stepper_child_stuck_in_a_step_dies_with_its_trainer(sig):
    """The child dies with the trainer however it ends, even stuck in an env's step, where it reads no EOF
    (issue #24: before, it slept on, orphaned)."""
    assert kill_owner_of_stuck_child(STUCK_IN_A_STEP, sig) == [], "the stepper child outlived its trainer"
