"""MiniGrid as the teacher sees it, through the registered ids and through make_teacher_env."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import synth.envs  # noqa: F401  (registers the ids)
from synth.envs.minigrid import TEACHER_ENVS, make_teacher_env, resolve_env_id
from synth.errors import ConfigError


@pytest.mark.parametrize("name", sorted(TEACHER_ENVS))
def test_registered_teacher_view_is_what_the_teacher_sees(name):
    env = gym.make(f"synth/{name}-Egocentric-v0")
    check_env(env.unwrapped, skip_render_check=True)
    ours = make_teacher_env(name, TEACHER_ENVS[name])
    a, _ = env.reset(seed=3)
    b, _ = ours.reset(seed=3)
    assert a.shape == (7, 7, 3) and a.dtype == np.uint8
    np.testing.assert_array_equal(a, b)
    for action in (2, 0, 2, 1, 5):
        np.testing.assert_array_equal(env.step(action)[0], ours.step(action)[0])
    assert env.unwrapped.max_steps == TEACHER_ENVS[name]


def test_generic_teacher_view_takes_env_and_limit():
    env = gym.make("synth/MiniGrid-Egocentric-v0", env_id="FourRooms", t_max=7)
    env.reset(seed=0)
    truncated = False
    for _ in range(7):
        _, _, terminated, truncated, _ = env.step(0)  # turning never reaches the goal
    assert truncated and not terminated


def test_unknown_env_id_suggests_the_closest():
    with pytest.raises(ConfigError, match="Did you mean: `KeyCorridorS3R3`"):
        resolve_env_id("KeyCoridorS3R3")


def test_an_exception_from_a_signal_handler_mid_step_is_never_lost():
    """A signal handler's exception (Ctrl-C's KeyboardInterrupt) raised while MiniGrid steps reaches the
    caller every time, with the numpy integer actions the vector envs pass. Before the view handed
    MiniGrid a Python int, numpy cleared most of them inside ``action == Actions.left``
    (numpy/numpy#20596): 1,479 of 2,000 alarms lost in the bare comparison."""
    import signal

    class Alarm(BaseException):  # like KeyboardInterrupt: no ``except Exception`` on the way may take it
        pass

    def raise_alarm(signum, frame):
        raise Alarm

    env = make_teacher_env("KeyCorridorS3R1", 50)
    env.reset(seed=0)
    env.step(0)  # Gymnasium's passive checker looks at the first step only, inside ``except Exception``
    previous = signal.signal(signal.SIGALRM, raise_alarm)
    raised = 0
    try:
        for trial in range(300):
            try:  # the timer is set inside: on a busy machine 0.2 ms can pass before setitimer returns
                signal.setitimer(signal.ITIMER_REAL, 0.0002)
                for _ in range(5000):  # ~0.3 s of steps: the alarm fires within the first few
                    _, _, terminated, truncated, _ = env.step(np.int64(trial % 6))
                    if terminated or truncated:
                        env.reset()
            except Alarm:
                raised += 1
            finally:
                signal.setitimer(signal.ITIMER_REAL, 0)
            env.reset()  # an interrupted step may leave the env half-updated
    finally:
        signal.signal(signal.SIGALRM, previous)
    assert raised == 300
