"""FilesEnv on a real pcmanfm, a real Xvfb, a real file system: no mocks."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from synth.envs import FILES_VARIANTS
from synth.envs.browser._watchdog import instance_pids
from synth.envs.files import FilesEnv, SystemPackageMissingError, Transition, View
from synth.envs.files.agents import ScriptedAgent, run_episode
from synth.envs.files.sandbox import hash_tree, snapshot
from synth.errors import ConfigError
from synth.pipeline.children import process_tree, running, wait_gone

pytestmark = pytest.mark.files


@pytest.fixture
def make_env():
    """``make_env(id, **kwargs)``; every env is closed after the test."""
    envs = []

    def _make(env_id="FilesEnv-v0", **kwargs):
        env = gym.make(env_id, **kwargs)
        envs.append(env)
        return env

    yield _make
    for env in envs:
        env.close()


def _act(env, name):
    return env.step(env.unwrapped.codec.names().index(name))[4]


def _point(env, name):
    """Nudge the cursor onto the row ``name`` with ordinary actions; returns the last info."""
    agent = ScriptedAgent(env)
    info = None
    for a in agent._point(env.unwrapped.view.item(name).centre):
        info = env.step(a)[4]
    return info


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat", "rb") as fh:
            state = fh.read().rsplit(b")", 1)[-1].split()[0]
    except OSError:
        return False
    return state != b"Z"


# --------------------------------------------------------------------------- API conformance


@pytest.mark.parametrize("env_id", sorted(FILES_VARIANTS))
def test_check_env_passes_without_warnings(env_id):
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make(env_id)
    try:
        assert gym.spec(env_id).nondeterministic
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            check_env(env.unwrapped)
            sb3_check_env(env.unwrapped, warn=True)
        assert [str(w.message) for w in caught] == []
        obs, info = env.reset(seed=0)
        space = env.observation_space
        if isinstance(space, gym.spaces.Dict):
            for k, sub in space.spaces.items():
                assert obs[k].dtype == np.uint8 and obs[k].shape == sub.shape
        else:
            assert obs.dtype == np.uint8 and obs.shape == space.shape
        assert info["goal"]["task"] == env.unwrapped.config.task
    finally:
        env.close()


def test_bad_input_is_a_config_error_with_a_hint():
    with pytest.raises(ConfigError, match="Did you mean: `observation_mode`"):
        FilesEnv(observation_mod="zoomed")
    with pytest.raises(ConfigError, match="Did you mean: `rename`"):
        FilesEnv(task="renam")
    with pytest.raises(ConfigError, match="Did you mean: `zoomed`"):
        FilesEnv(observation_mode="zoome")
    with pytest.raises(ConfigError, match="levels 0..1, got level=5"):
        FilesEnv(task="mkdir", level=5)
    with pytest.raises(ConfigError, match="shaping must be a callable"):
        FilesEnv(shaping=3)


def test_missing_xvfb_names_the_debian_package(monkeypatch, tmp_path):
    monkeypatch.setenv("PATH", str(tmp_path))
    with pytest.raises(SystemPackageMissingError, match=r"apt-get install -y xvfb"):
        FilesEnv()


# --------------------------------------------------------------------------- episodes


def test_same_seed_same_tree_goal_and_frame(make_env):
    env = make_env("FilesEnv-Copy-L1-v0", observation_mode="full")
    o1, i1 = env.reset(seed=5)
    home = env.unwrapped.home
    t1 = snapshot(home)
    o2, i2 = env.reset(seed=6)
    t2 = snapshot(home)
    o3, i3 = env.reset(seed=5)
    assert snapshot(home) == t1 and t1 != t2
    assert i1["goal"] == i3["goal"] and i1["cursor"] == i3["cursor"]
    assert (i1["goal"], i1["cursor"]) != (i2["goal"], i2["cursor"])
    assert np.array_equal(o1, o3)


def test_actions_and_info(make_env):
    env = make_env("FilesEnv-Delete-L0-v0", observation_mode="both", cursor_step=10)
    obs, info = env.reset(seed=1)
    goal = info["goal"]
    assert info["folder"] == "" and not info["outside"] and info["selection"] == []
    # The cursor starts on the goal's row; the zoomed crop has the cursor hotspot at its centre.
    assert env.unwrapped.view.item_at(*info["cursor"]) == goal["cursor_on"]
    assert (obs["zoomed"][48, 48] == 0).all()
    x0, y0 = info["cursor"]
    info = _act(env, "move_right")
    assert info["cursor"] == (x0 + 10, y0) and info["clicked"] == ""
    info = _act(env, "click")
    assert info["clicked"] == goal["source"] and info["clicked_now"]
    assert info["selection"] == [goal["source"]]
    _, reward, terminated, _, info = env.step(env.unwrapped.codec.names().index("key:Delete"))
    assert info["tree_change"]["removed"] == [goal["source"]]
    assert reward == 1.0 and terminated and info["is_success"]
    # Deleted into the sandbox's own trash, not the host's.
    trash = env.unwrapped.home / ".local/share/Trash/files"
    assert [p.name for p in trash.iterdir()] == [goal["source"]]


def test_open_a_folder_and_go_back_up(make_env):
    env = make_env("FilesEnv-Open-L0-v0")
    _, info = env.reset(seed=2)
    target = info["goal"]["source"]
    _act(env, "click")
    info = _act(env, "key:Enter")
    assert info["folder"] == target and info["is_success"]
    assert sorted(info["items"]) == sorted(
        p.split("/")[-1] for p in snapshot(env.unwrapped.home) if p.count("/") == 1
        and p.startswith(target + "/"))
    info = _act(env, "key:alt+Up")
    assert info["folder"] == ""


def test_click_then_key_and_double_click_reach_pcmanfm(make_env):
    env = make_env("FilesEnv-Rename-L0-v0")
    _, info = env.reset(seed=10000)
    _act(env, "click")
    info = _act(env, "key:F2")  # sent at once, pcmanfm would drop it: the env spaces it
    for _ in range(5):
        if info["dialog"]:
            break
        info = _act(env, "release")
    assert info["dialog"] == "Rename File"
    env2 = make_env("FilesEnv-Open-L0-v0")
    _, info = env2.reset(seed=2)
    _act(env2, "click")
    info = _act(env2, "click")  # same spot, very next step: a double click opens the folder
    assert info["folder"] == info["goal"]["source"] and info["is_success"]


@pytest.mark.parametrize("env_id", ["FilesEnv-Open-L3-v0", "FilesEnv-Select-L3-v0",
                                    "FilesEnv-Copy-L2-v0", "FilesEnv-Move-L1-v0",
                                    "FilesEnv-Rename-L2-v0", "FilesEnv-Delete-L2-v0",
                                    "FilesEnv-Mkdir-L1-v0", "FilesEnv-Find-L0-v0"])
def test_scripted_agent_solves_the_task_on_the_real_file_system(make_env, env_id):
    env = make_env(env_id)
    res = run_episode(env, ScriptedAgent(env), seed=3)
    assert res["success"], res
    goal = env.unwrapped.goal
    tree = snapshot(env.unwrapped.home)
    if goal.task in ("copy", "move", "find"):
        assert f"{goal.target}/{goal.source.split('/')[-1]}" in tree
        assert (goal.source in tree) == (goal.task == "copy")
    elif goal.task == "mkdir":
        assert tree[goal.target].kind == "dir"


def test_absolute_actions_reach_the_goal(make_env):
    env = make_env("FilesEnv-Move-L2-v0", action_mode="absolute")
    assert isinstance(env.action_space, gym.spaces.MultiDiscrete)
    res = run_episode(env, ScriptedAgent(env), seed=0)
    assert res["success"] and res["steps"] < 20, res


def test_reset_regenerates_the_sandbox_and_shaping_sees_typed_transitions(make_env):
    seen = []

    def shaping(tr: Transition) -> float:
        seen.append(tr)
        return -0.01

    env = make_env("FilesEnv-Select-L0-v0", shaping=shaping)
    env.reset(seed=0)
    home = env.unwrapped.home
    first = snapshot(home)
    (home / "stray.txt").write_text("left over")
    _, reward, terminated, _, _ = env.step(env.unwrapped.codec.names().index("click"))
    assert terminated and reward == pytest.approx(0.99)
    tr = seen[-1]
    assert isinstance(tr.old_view, View) and isinstance(tr.new_view, View)
    assert "stray.txt" in tr.new_tree and "stray.txt" not in tr.old_tree and tr.success
    env.reset(seed=0)
    assert snapshot(home) == first


# --------------------------------------------------------------------------- isolation


ESCAPE_KEYS = ("Enter", "Escape", "Delete", "ctrl+l", "ctrl+a", "ctrl+x", "ctrl+v")


def test_escapes_leave_the_decoy_outside_untouched(make_env, tmp_path):
    decoy = tmp_path / "decoy"
    (decoy / "inner").mkdir(parents=True)
    (decoy / "secret.txt").write_text("do not touch")
    (decoy / "inner" / "data.csv").write_text("1,2,3")
    before = hash_tree(decoy)
    typed = (str(decoy), f"/home/user/../../..{decoy}", f"/home/user/../..{tmp_path}")
    env = make_env("FilesEnv-Open-L1-v0", keys=ESCAPE_KEYS + typed, max_steps=500)
    env.reset(seed=0)
    u = env.unwrapped
    home = u.home
    # Symlinks out of the sandbox, to the decoy folder and to a file in it.
    (home / "link_dir").symlink_to(decoy)
    (home / "link_file.txt").symlink_to(decoy / "secret.txt")
    time.sleep(0.3)
    _act(env, "release")  # a no-op step: the view picks the links up
    for link in ("link_dir", "link_file.txt"):
        _point(env, link)
        _act(env, "click")
        info = _act(env, "key:Enter")
        assert not {"secret.txt", "inner"} & set(info["items"]), info
        _act(env, "key:Escape")
        _point(env, link)
        _act(env, "click")
        info = _act(env, "key:Delete")
    # Typed paths in the location bar: absolute, and with `..` climbing out of home.
    for text in typed:
        _act(env, "key:ctrl+l")
        _act(env, f"type:{text}")
        info = _act(env, "key:Enter")
        assert not {"secret.txt", "inner", "decoy"} & set(info["items"]), info
        for _ in range(2):
            _act(env, "key:Escape")
    # Whatever is open now (the jail's empty view of the path, or home): select all, cut,
    # and paste; then drag a sandbox file onto the path bar's root button and the screen edge.
    _act(env, "key:ctrl+a")
    _act(env, "key:ctrl+x")
    _act(env, "key:ctrl+v")
    env.reset(seed=1)
    name = next(i.name for i in u.view.items if "." in i.name)
    _point(env, name)
    _act(env, "press")
    for _ in range(12):
        _act(env, "move_up_left")
    _act(env, "release")
    assert hash_tree(decoy) == before
    assert not (home / "link_dir" / "secret.txt").exists() or hash_tree(decoy) == before


def test_instances_side_by_side_see_only_their_own_sandbox(make_env):
    a = make_env("FilesEnv-Delete-L0-v0", keys=("Enter", "Delete", "ctrl+l"), max_steps=50)
    b = make_env("FilesEnv-Delete-L0-v0", max_steps=50)
    a.reset(seed=0)
    b.reset(seed=0)
    ua, ub = a.unwrapped, b.unwrapped
    assert ua.display != ub.display and ua.home != ub.home
    tree_b = snapshot(ub.home)
    # A types B's sandbox path (on the host) into its location bar: it does not exist in A.
    a2 = make_env("FilesEnv-Delete-L0-v0", keys=("Enter", "Escape", "ctrl+l", str(ub.home)))
    a2.reset(seed=1)  # another tree than B's, so a listing of B's names would be B's
    own = {p for p in snapshot(a2.unwrapped.home) if "/" not in p}
    b_top = {p for p in tree_b if "/" not in p}
    assert b_top - own
    _act(a2, "key:ctrl+l")
    _act(a2, f"type:{ub.home}")
    info = _act(a2, "key:Enter")
    # pcmanfm may show the typed path in its path bar, but the folder is not there: nothing
    # of B's is listed (A2 may still list its own home).
    assert not (set(info["items"]) & b_top) - own
    # A deletes its goal file; B's identical file stays.
    _act(a, "click")
    info = _act(a, "key:Delete")
    assert info["is_success"]
    assert snapshot(ub.home) == tree_b


def test_the_session_bus_and_its_services_write_nothing_outside_the_instance(make_env, tmp_path, monkeypatch):
    """The session bus and what it activates run in the file manager's jail (issue #24: they ran with the
    host's whole filesystem writable). The jail's HOME is made a decoy home of this test's own on the host;
    during an episode an app asks the bus's dconf service to store a setting, as GTK apps do: it lands in
    the sandbox, and the decoy hashes the same before and after."""
    from synth.envs.files import env as env_module
    from synth.envs.files import manager

    decoy = tmp_path / "decoy-home"
    (decoy / ".config" / "dconf").mkdir(parents=True)
    (decoy / ".config" / "dconf" / "note.txt").write_text("the host user's settings")
    monkeypatch.setattr(manager, "JAIL_HOME", str(decoy))
    monkeypatch.setattr(env_module, "JAIL_HOME", str(decoy))
    before = hash_tree(decoy)
    env = make_env("FilesEnv-Select-L1-v0")
    info = env.reset(seed=0)[1]
    assert info["folder"] == ""
    u = env.unwrapped
    for name in ("move_down", "click", "move_right"):
        _act(env, name)
    setting = subprocess.run(  # through the instance's bus, to its dconf service; returns once written
        ["gsettings", "set", "org.gnome.desktop.interface", "cursor-size", "31"],
        env=manager.sandbox_env(u.instance_dir, u.display), capture_output=True, text=True, timeout=60)
    assert setting.returncode == 0, setting.stderr
    _act(env, "move_up")
    assert hash_tree(decoy) == before, sorted(str(p.relative_to(decoy)) for p in decoy.rglob("*"))
    assert (u.home / ".config" / "dconf" / "user").is_file()  # the service wrote the jail's HOME: the sandbox


# --------------------------------------------------------------------------- faults


def _wait_dead(pid: int, timeout_s: float = 5.0) -> None:
    """Until ``pid`` is a zombie or gone (a SIGKILLed process dies when it is next scheduled)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            with open(f"/proc/{pid}/stat", "rb") as f:
                if f.read().rsplit(b")", 1)[-1].split()[0] in (b"Z", b"X"):
                    return
        except OSError:
            return
        time.sleep(0.005)
    raise AssertionError(f"pid {pid} still running {timeout_s} s after SIGKILL")


def test_killed_file_manager_is_restarted_within_the_step(make_env):
    env = make_env("FilesEnv-Copy-L1-v0")
    env.reset(seed=4)
    pid = env.unwrapped.manager_pid
    os.kill(pid, signal.SIGKILL)
    _wait_dead(pid)  # the kill has landed (kill() only queues the signal): the step must see it
    info = _act(env, "move_down")
    assert "restarted" in info["warning"] and info["restarts"] == 1
    assert env.unwrapped.manager_pid not in (None, pid)
    assert info["items"] and info["folder"] == ""
    # The episode goes on: the scripted agent still solves it.
    agent = ScriptedAgent(env)
    agent.reset(info)
    for _ in range(150):
        _, _, term, trunc, info = env.step(agent.act(None, info))
        if term or trunc:
            break
    assert info["is_success"]


def test_hung_file_manager_is_restarted_within_the_step(make_env):
    env = make_env("FilesEnv-Select-L1-v0")
    env.reset(seed=0)
    pid = env.unwrapped.manager_pid
    os.kill(pid, signal.SIGSTOP)
    try:
        t = time.monotonic()
        info = _act(env, "click")
        assert time.monotonic() - t < 10
        assert "restarted" in info["warning"] and info["restarts"] == 1
        assert info["items"]
    finally:
        if _alive(pid):
            os.kill(pid, signal.SIGKILL)


def test_close_leaves_no_process_and_no_sandbox(make_env):
    env = make_env("FilesEnv-v0")
    env.reset(seed=0)
    u = env.unwrapped
    folder = u.instance_dir
    pids = instance_pids(folder) + [u.manager_pid]
    assert len(pids) >= 4  # Xvfb, the session, the jail, the reader, pcmanfm
    env.close()
    time.sleep(0.2)
    assert [p for p in pids if _alive(p)] == []
    assert not os.path.exists(folder)


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM], ids=["sigkill", "sigterm"])
def test_killed_owner_leaves_no_process_and_no_sandbox(sig):
    """Every process the env started (Xvfb, the session bus and what it activated, the jail, pcmanfm,
    the reader, the watchdog: the owner's whole tree) ends after the owner's SIGKILL or SIGTERM."""
    script = textwrap.dedent(
        """
        import os, signal, sys, time, gymnasium as gym, synth.envs
        env = gym.make("FilesEnv-v0")
        env.reset(seed=0)
        print(env.unwrapped.instance_dir, flush=True)
        time.sleep(600)
        """
    )
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    tree = {}
    try:
        folder = proc.stdout.readline().strip()
        tree = process_tree(proc.pid)
        assert len(tree) >= 6, tree  # the owner, Xvfb, the session, the jail, the reader, the watchdog
        proc.send_signal(sig)
        assert proc.wait(timeout=60) == -sig
        assert wait_gone(tree, 30) == []  # the bound only ends a failing test
        deadline = time.monotonic() + 30
        while os.path.exists(folder) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not os.path.exists(folder)
    finally:
        for pid in running({**tree, **process_tree(proc.pid)}):  # nothing left running if the test fails
            os.kill(pid, signal.SIGKILL)


def test_cli_records_frames(tmp_path):
    out = subprocess.run(
        [sys.executable, "-m", "synth.envs.cli", "files", "--task", "select", "--level", "0",
         "--record", str(tmp_path / "rec")], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    frames = sorted((tmp_path / "rec" / "episode_000").glob("frame_*.png"))
    assert len(frames) == 2  # the reset and the one click that selects the file
    assert '"success_rate": 1.0' in (tmp_path / "rec" / "summary.json").read_text()
    bad = subprocess.run([sys.executable, "-m", "synth.envs.cli", "files", "--task", "opn"],
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "Did you mean: `open`" in bad.stderr


@pytest.mark.slow
def test_ppo_trains_on_files_env(make_env):
    from stable_baselines3 import PPO

    env = make_env("FilesEnv-Select-L0-v0", max_steps=8)
    model = PPO("CnnPolicy", env, n_steps=32, batch_size=16, n_epochs=1, seed=0, verbose=0,
                policy_kwargs={"features_extractor_kwargs": {"features_dim": 32}})
    model.learn(total_timesteps=64)
    assert model.num_timesteps >= 64
