"""The numpy egocentric view (synth/envs/minigrid_view.py) against MiniGrid's own ``gen_obs``.

Two kinds of evidence, on every MiniGrid task the pipelines use:

* random episodes, stepped side by side on an env with MiniGrid's view and one with ours, from the
  same seed with the same actions: observations, rewards and ends identical at every step, and at
  every step our view equals ``MiniGridEnv.gen_obs`` called on the same env;
* scripted states: the agent put on every cell in all four directions (the world's edges, inside
  walls), doors opened, closed and locked, objects carried, objects moved or removed between
  views, walls seen through: each view equal to ``gen_obs``'s.

The slow test runs the same over many more steps.
"""

from __future__ import annotations

import numpy as np
import pytest
from minigrid.core.world_object import Ball, Box, Door, Key, Wall
from minigrid.minigrid_env import MiniGridEnv

from synth.envs.minigrid import EgocentricImage, make_env, make_teacher_env
from synth.envs.minigrid_view import NumpyView, use_numpy_view

#: Every MiniGrid task of pipelines/*.yaml (grep -h env_id pipelines/*.yaml), with Unlock of TEACHER_ENVS.
TASKS = ["KeyCorridorS3R1", "KeyCorridorS3R2", "KeyCorridorS3R3", "FourRooms", "Unlock", "UnlockPickup",
         "MemoryS13", "DoorKey-8x8"]


def _pair(task: str, t_max: int = 200):
    """(MiniGrid's view, ours): the teacher's wrapper over the same task."""
    return (EgocentricImage(make_env(task, max_steps=t_max), numpy_view=False),
            EgocentricImage(make_env(task, max_steps=t_max)))


def _biased_actions(rng: np.random.Generator, n: int) -> np.ndarray:
    """Random actions with more forward, pickup, drop and toggle than uniform: doors get opened and
    objects carried within a few hundred steps."""
    return rng.choice(7, size=n, p=[0.15, 0.15, 0.3, 0.12, 0.08, 0.17, 0.03])


def _check_episodes(task: str, steps: int, seed: int) -> None:
    """Step both envs ``steps`` times from ``seed``; assert identical outcomes at every step."""
    theirs, ours = _pair(task)
    assert isinstance(ours.unwrapped.__dict__.get("gen_obs"), NumpyView)
    assert "gen_obs" not in theirs.unwrapped.__dict__
    rng = np.random.default_rng(seed)
    a, _ = theirs.reset(seed=seed)
    b, _ = ours.reset(seed=seed)
    np.testing.assert_array_equal(a, b)
    for action in _biased_actions(rng, steps):
        ra, rb = theirs.step(action), ours.step(action)
        np.testing.assert_array_equal(ra[0], rb[0])
        assert ra[1:4] == rb[1:4]
        core = ours.unwrapped
        np.testing.assert_array_equal(rb[0], MiniGridEnv.gen_obs(core)["image"])
        if ra[2] or ra[3]:
            a, _ = theirs.reset()
            b, _ = ours.reset()
            np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("task", TASKS)
def test_random_episodes_equal_minigrids_view(task):
    _check_episodes(task, 400, seed=1)


def _scripted_views(task: str, seed: int, n_layouts: int) -> int:
    """Views of scripted states (see the module docstring), each checked; how many were checked."""
    env = make_env(task, max_steps=200).unwrapped
    assert use_numpy_view(env)
    view = env.gen_obs
    rng = np.random.default_rng(seed)
    checked = 0
    for layout in range(n_layouts):
        env.reset(seed=seed + layout)
        grid = env.grid
        doors = [o for o in grid.grid if isinstance(o, Door)]
        for see_through in (False, True):
            env.see_through_walls = see_through
            for k in range(grid.width * grid.height):
                for d in range(4):
                    env.agent_pos, env.agent_dir = (k % grid.width, k // grid.width), d
                    for door in doors:  # open, closed or locked, changed in place between views
                        door.is_locked = bool(rng.random() < 0.3)
                        door.is_open = not door.is_locked and bool(rng.random() < 0.5)
                    env.carrying = [None, Key("yellow"), Ball("blue"), Box("red")][rng.integers(4)]
                    if rng.random() < 0.1:  # the world changes between views: a cell holds another object
                        x, y = rng.integers(grid.width), rng.integers(grid.height)
                        grid.set(x, y, [None, Wall(), Ball("purple"), Door("green", is_open=True)][rng.integers(4)])
                        doors = [o for o in grid.grid if isinstance(o, Door)]
                    np.testing.assert_array_equal(view()["image"], MiniGridEnv.gen_obs(env)["image"],
                                                  err_msg=f"{task} layout {layout} cell {k} dir {d}")
                    checked += 1
    return checked


@pytest.mark.parametrize("task", TASKS)
def test_scripted_states_equal_minigrids_view(task):
    assert _scripted_views(task, seed=7, n_layouts=1) >= 3 * 3 * 4 * 2


def test_the_makers_use_the_numpy_view():
    env = make_teacher_env("KeyCorridorS3R3", 200)
    assert isinstance(env.unwrapped.__dict__["gen_obs"], NumpyView)
    obs, _ = env.reset(seed=0)
    assert obs.flags.writeable and obs.dtype == np.uint8 and obs.shape == (7, 7, 3)
    assert obs is not env.step(0)[0]  # a new array every time, as MiniGrid gives


def test_a_view_of_its_own_keeps_minigrids():
    class OwnView(type(make_env("Unlock").unwrapped)):
        def gen_obs(self):
            return super().gen_obs()

    env = OwnView()
    assert not use_numpy_view(env) and "gen_obs" not in env.__dict__
    assert not use_numpy_view(make_env("CartPole-v1"))


@pytest.mark.slow
@pytest.mark.parametrize("task", TASKS)
def test_many_steps_and_states_equal_minigrids_view(task):
    for seed in range(4):
        _check_episodes(task, 5000, seed=seed)
    _scripted_views(task, seed=11, n_layouts=5)
