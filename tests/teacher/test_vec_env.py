"""ForkedVecEnv: SB3's DummyVecEnv with half its envs stepped by a forked worker, the same values."""

import os
import signal
import warnings

import numpy as np
import pytest
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv

from synth.envs.minigrid import make_teacher_env
from synth.teacher.training import _vec_step
from synth.teacher.vec_env import ForkedVecEnv
from tests.conftest import kill_owner_of_stuck_child


def pair(n_envs=5, t_max=7):
    """The same envs as a DummyVecEnv and as a ForkedVecEnv (t_max 7: episodes end by the time limit)."""
    kw = dict(n_envs=n_envs, seed=3, env_kwargs={"env_id": "MiniGrid-KeyCorridorS3R1-v0", "t_max": t_max})
    return make_vec_env(make_teacher_env, vec_env_cls=DummyVecEnv, **kw), make_vec_env(make_teacher_env, vec_env_cls=ForkedVecEnv, **kw)


def assert_same_step(x, y):
    for u, v in zip(x[:3], y[:3]):
        np.testing.assert_array_equal(u, v)
    for a, b in zip(x[3], y[3]):
        assert a.keys() == b.keys()
        assert a["TimeLimit.truncated"] == b["TimeLimit.truncated"]
        if "terminal_observation" in a:
            np.testing.assert_array_equal(a["terminal_observation"], b["terminal_observation"])
            assert (a["episode"]["r"], a["episode"]["l"]) == (b["episode"]["r"], b["episode"]["l"])


def test_forked_vec_env_steps_resets_and_seeds_as_dummy_vec_env():
    dummy, forked = pair()
    try:
        assert forked.split == 2 and forked._proc.is_alive()
        np.testing.assert_array_equal(dummy.reset(), forked.reset())
        rng, ends = np.random.default_rng(0), 0
        for _ in range(40):
            actions = rng.integers(0, 7, size=5)
            x, y = dummy.step(actions), forked.step(actions)
            assert_same_step(x, y)
            ends += int(x[2].sum())
        assert ends >= 20  # both halves went through several resets
        for venv in (dummy, forked):  # seeds given for the next reset only, as SB3's VecEnv.seed does
            venv.seed(11)
        np.testing.assert_array_equal(dummy.reset(), forked.reset())
        actions = rng.integers(0, 7, size=5)
        assert_same_step(dummy.step(actions), _vec_step(forked, actions))
    finally:
        dummy.close()
        forked.close()


def test_calls_by_index_reach_the_process_holding_each_env():
    with warnings.catch_warnings():  # VecEnv.__init__ reads render_mode before the fork: from the envs,
        warnings.simplefilter("error", UserWarning)  # not SB3's "not defined" warning and a guess
        dummy, forked = pair()
    try:
        assert forked.render_mode == dummy.render_mode
        assert forked.env_is_wrapped(Monitor) == [True] * 5
        assert forked.get_attr("max_steps") == dummy.get_attr("max_steps") == [7] * 5
        forked.set_attr("marker", 3, indices=[1, 4])
        assert forked.get_attr("marker", indices=[4, 1]) == [3, 3]
        forked.reset()
        forked.step(np.zeros(5, dtype=np.int64))
        # the worker's copy of env 4 is the one stepped: its step count moved, not this process's copy
        assert forked.env_method("get_wrapper_attr", "step_count", indices=[1, 4]) == [1, 1]
        assert getattr(forked.envs[4].unwrapped, "step_count", None) != 1
        with pytest.raises(RuntimeError, match="teacher env worker: AttributeError"):
            forked.env_method("no_such_method", indices=[4])
        assert forked.get_attr("max_steps", indices=[4]) == [7]  # the worker goes on after an error
    finally:
        dummy.close()
        forked.close()


def test_dead_worker_is_one_clear_error_and_close_ends_it():
    _, forked = pair(n_envs=2)
    forked.reset()
    os.kill(forked._proc.pid, signal.SIGKILL)
    forked._proc.join(timeout=10)
    with pytest.raises(RuntimeError, match=r"^the teacher's env worker process died"):
        forked.step(np.zeros(2, dtype=np.int64))
    forked.close()
    forked.close()  # a second close is a no-op
    _, live = pair(n_envs=2)
    live.close()
    assert live._proc.exitcode == 0


def test_forked_vec_env_needs_two_envs():
    with pytest.raises(ValueError, match="at least 2 envs"):
        pair(n_envs=1)


STEP_UNTIL_INTERRUPTED = """
import signal
# as in a terminal: a test run in the background (nohup, a shell's `&`) inherits SIGINT ignored
signal.signal(signal.SIGINT, signal.default_int_handler)
import numpy as np
from stable_baselines3.common.env_util import make_vec_env
from synth.envs.minigrid import make_teacher_env
from synth.teacher.vec_env import ForkedVecEnv
env = make_vec_env(make_teacher_env, n_envs=2, seed=0, vec_env_cls=ForkedVecEnv,
                   env_kwargs={"env_id": "MiniGrid-KeyCorridorS3R1-v0", "t_max": 50})
env.reset()
try:
    env.step(np.zeros(2, dtype=np.int64))
    print("stepping", flush=True)  # in the try, after a first step: a Ctrl-C once this is read lands mid-stepping
    while True:
        env.step(np.zeros(2, dtype=np.int64))
except KeyboardInterrupt:
    env.close()
    print("worker exit code", env._proc.exitcode, flush=True)
"""


def test_ctrl_c_stops_the_worker_quietly_through_its_parent():
    """Ctrl-C reaches the whole process group: the worker ignores it, the parent stops it."""
    import subprocess
    import sys

    proc = subprocess.Popen([sys.executable, "-W", "ignore", "-c", STEP_UNTIL_INTERRUPTED], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True)
    try:
        assert proc.stdout.readline() == "stepping\n"
        os.killpg(proc.pid, signal.SIGINT)
        out, _ = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:  # a failed test leaves nothing stepping in the background
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 0 and "Traceback" not in out, out
    assert out.strip().splitlines()[-1] == "worker exit code 0"


def test_an_error_in_this_process_half_leaves_the_worker_in_step():
    """A sub-env of this process raising mid-step: the error is raised and the worker's answer is still
    read, so the next request gets its own answer."""
    dummy, forked = pair(n_envs=4)
    try:
        for venv in (dummy, forked):
            venv.reset()
        original = forked.envs[0].step
        forked.envs[0].step = lambda action: (_ for _ in ()).throw(ValueError("broken env"))
        with pytest.raises(ValueError, match="broken env"):
            forked.step(np.zeros(4, dtype=np.int64))
        for i in (2, 3):  # what that step did: the worker's half stepped, this process's stopped at env 0
            dummy.envs[i].step(0)
        forked.envs[0].step = original
        assert forked.get_attr("max_steps", indices=[3]) == [7]
        actions = np.ones(4, dtype=np.int64)
        np.testing.assert_array_equal(dummy.step(actions)[0], forked.step(actions)[0])
    finally:
        dummy.close()
        forked.close()


def test_worker_exits_when_its_parent_is_killed():
    """A SIGKILLed training process (a killed run) leaves no worker behind: the worker reads EOF."""
    import subprocess
    import sys
    import time

    script = STEP_UNTIL_INTERRUPTED.replace('print("stepping", flush=True)', 'print(env._proc.pid, flush=True)')
    proc = subprocess.Popen([sys.executable, "-W", "ignore", "-c", script], stdout=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        worker = int(proc.stdout.readline())
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and os.path.exists(f"/proc/{worker}"):
            time.sleep(0.05)
        assert not os.path.exists(f"/proc/{worker}"), "the worker outlived its parent"
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)  # nothing left running if the test fails
        except ProcessLookupError:
            pass


def test_the_waiter_stops_polling_where_another_process_needs_the_core(monkeypatch):
    """Polls that got less CPU than wall time (another process ran on the core) switch polling off;
    after its blocking spell the waiter polls again to look. Real pipes, messages sent beside."""
    import threading
    import time

    from multiprocessing import Pipe

    from synth.teacher import vec_env

    def waits(waiter, n, delay):
        ours, theirs = Pipe()

        def send():
            for i in range(n):
                time.sleep(delay)
                theirs.send(i)

        sender = threading.Thread(target=send)
        sender.start()
        for i in range(n):
            waiter(ours)
            assert ours.recv() == i
        sender.join()

    shared = vec_env._Waiter()
    monkeypatch.setattr(vec_env.time, "thread_time", lambda: time.perf_counter() * 0.5)  # half the core
    waits(shared, vec_env.PROBE_WAITS, 0.0002)
    assert shared.spin_s == 0.0
    waits(shared, 8 * vec_env.PROBE_WAITS - 1, 0.0)
    assert shared.spin_s == 0.0
    waits(shared, 1, 0.0)
    assert shared.spin_s == vec_env.SPIN_S  # polls again, to see whether the core is free now
    own = vec_env._Waiter()
    monkeypatch.setattr(vec_env.time, "thread_time", time.perf_counter)  # the core to itself
    waits(own, vec_env.PROBE_WAITS, 0.0002)
    assert own.spin_s == vec_env.SPIN_S


STUCK_IN_A_STEP = """
import os, time
import gymnasium as gym
import numpy as np
from stable_baselines3.common.env_util import make_vec_env
from synth.envs.minigrid import make_teacher_env
from synth.teacher.vec_env import ForkedVecEnv
OWNER = os.getpid()
class Stuck(gym.Wrapper):  # a step that never returns, in the worker only
    def step(self, action):
        if os.getpid() != OWNER:
            print("stuck", flush=True)
            time.sleep(3600)
        return self.env.step(action)
env = make_vec_env(lambda **kw: Stuck(make_teacher_env(**kw)), n_envs=2, seed=0, vec_env_cls=ForkedVecEnv,
                   env_kwargs={"env_id": "MiniGrid-KeyCorridorS3R1-v0", "t_max": 7})
env.reset()
env.step(np.zeros(2, dtype=np.int64))
"""


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM], ids=["sigkill", "sigterm"])
def test_a_worker_stuck_in_a_step_dies_with_its_parent(sig):
    """The worker dies with the training process however it ends, even stuck in an env's step, where it
    reads no EOF (issue #24: before, it slept on, orphaned)."""
    assert kill_owner_of_stuck_child(STUCK_IN_A_STEP, sig) == [], "the worker outlived its parent"
