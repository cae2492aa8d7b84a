"""BrowserEnv on a real Chromium, real pages, no mocks."""

from __future__ import annotations

import gc
import os
import signal
import subprocess
import sys
import textwrap
import time
import warnings
import weakref

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from synth.envs import BROWSER_VARIANTS
from synth.envs.browser import BrowserEnv, ChromiumMissingError
from synth.envs.browser.agents import RandomAgent, ScriptedAgent, run_episode

from synth.envs.browser._watchdog import instance_pids as profile_pids
from synth.envs.browser.chromium import chromium_pids as _all_chromium_pids
from synth.envs.browser.chromium import profile_prefix
from synth.pipeline.children import process_tree, running, wait_gone

pytestmark = [pytest.mark.browser, pytest.mark.usefixtures("warm_driver")]

LINK_PAGE = """<!doctype html><html><head><style>
body{margin:0;font:20px DejaVu Sans,sans-serif;caret-color:transparent}
a{position:absolute;left:40px;top:40px;font-size:32px}
p{position:absolute;left:40px;top:200px;width:560px;margin:0}
</style></head><body>
<a id="go" href="second.html">Second page</a>
<p id="text">First sentence is here. The second sentence is the one to select. Third one ends it.</p>
<div style="height:3000px"></div>
</body></html>"""


@pytest.fixture
def local_site(tmp_path):
    (tmp_path / "index.html").write_text(LINK_PAGE)
    (tmp_path / "second.html").write_text("<!doctype html><title>Second</title><p>Arrived.</p>")
    (tmp_path / "hang.html").write_text(
        "<!doctype html><button id=b style='font-size:40px' onclick='while(true){}'>hang</button>"
    )
    (tmp_path / "leak.html").write_text("<!doctype html><p>leak</p>")
    return tmp_path


def chromium_pids() -> set[int]:
    """Chromium processes this test session started that no *other* live instance owns.

    Only processes whose command line names a profile folder of this session count (its
    label, ``conftest.py``): a Chromium of another job on the machine is none of ours, leaked
    or not. Other instances of this session (a vector env in another test) carry their own
    profile folder on their command lines; anything else that appears and stays would be a
    leak of the instance under test.
    """
    out = set()
    for pid in _all_chromium_pids():
        try:
            with open(f"/proc/{pid}/cmdline", "rb") as fh:
                cmd = fh.read()
        except OSError:
            continue
        if not started_by_this_session(cmd):
            continue
        for arg in cmd.split(b"\0"):
            if b"synth-browserenv-" in arg:
                folder = arg.split(b"=", 1)[-1].split(b"/crash")[0]
                if os.path.isdir(folder) and not _mine(folder):
                    break
        else:
            out.add(pid)
    return out


def started_by_this_session(cmd: bytes) -> bool:
    """Whether a command line names a profile folder of this test session (``conftest.py``)."""
    return profile_prefix().encode() in cmd


_OURS: set[bytes] = set()


def _mine(folder: bytes) -> bool:
    return folder in _OURS


def _track(profile: str) -> str:
    _OURS.add(profile.encode())
    return profile


def _action(env, name):
    return env.unwrapped.codec.names().index(name)


def _move_to(env, x, y):
    """Nudge the cursor onto (x, y) (within half a step); returns the last step's info."""
    agent = ScriptedAgent(env)
    info = None
    for a in agent._moves_to(x, y):
        info = env.step(a)[4]
    return info


# --------------------------------------------------------------------------- API conformance


# The MiniWoB++ ids: one per family in test_browser_miniwob.py (on the browser that family's
# tests share), all of them in `bench/bench_browser.py miniwob` (a Chromium launch each).
@pytest.mark.parametrize("env_id", sorted(i for i in BROWSER_VARIANTS if "-MiniWoB-" not in i))
def test_check_env_passes_without_warnings(env_id):
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make(env_id)
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            check_env(env.unwrapped)
            sb3_check_env(env.unwrapped, warn=True)
        assert [str(w.message) for w in caught] == []
        obs, _ = env.reset(seed=0)
        space = env.observation_space
        if isinstance(space, gym.spaces.Dict):
            for k, sub in space.spaces.items():
                assert obs[k].dtype == np.uint8 and obs[k].shape == sub.shape
        else:
            assert obs.dtype == np.uint8 and obs.shape == space.shape
    finally:
        env.close()


def test_bad_kwargs_name_the_closest_choice():
    with pytest.raises(ValueError, match="Did you mean: `observation_mode`"):
        BrowserEnv(observation_mod="zoomed")
    with pytest.raises(ValueError, match="Did you mean: `zoomed`"):
        BrowserEnv(observation_mode="zoom")
    with pytest.raises(ValueError, match="Did you mean: `scroll`"):
        BrowserEnv(reward_weights={"scrol": 1.0})
    with pytest.raises(ValueError, match="outside the local web"):
        BrowserEnv(start_url="http://example.com/")


def test_missing_chromium_says_how_to_install():
    with pytest.raises(ChromiumMissingError, match="apt-get install -y chromium"):
        BrowserEnv(chromium_path="/nonexistent/chromium")


def test_obs_modes_shapes_and_cursor_drawn(make_env):
    env = make_env("BrowserEnv-Both-v0", fovea_size=(64, 48), full_size=(200, 150))
    obs, info = env.reset(seed=3)
    assert obs["full"].shape == (150, 200, 3) and obs["zoomed"].shape == (48, 64, 3)
    # The cursor sprite's black hotspot is at the crop centre.
    assert (obs["zoomed"][24, 32] == 0).all()
    frame = env.render()
    x, y = info["cursor"]
    assert frame.shape == (480, 640, 3) and (frame[y, x] == 0).all()


def test_reset_seed_makes_site_task_and_frame_deterministic(make_env):
    env = make_env("BrowserEnv-Form-L3-v0")
    o1, i1 = env.reset(seed=7)
    o2, i2 = env.reset(seed=8)
    o3, i3 = env.reset(seed=7)
    assert i1["goal"]["values"] == i3["goal"]["values"]
    assert i1["cursor"] == i3["cursor"]
    assert np.array_equal(o1, o3)
    assert env.unwrapped.web.pages  # web regenerated
    assert (i1["goal"]["values"], i1["cursor"]) != (i2["goal"]["values"], i2["cursor"])


# --------------------------------------------------------------------------- action effects


def test_each_action_does_what_it_says(make_env, local_site):
    env = make_env("BrowserEnv-v0", start_url=str(local_site), cursor_step=10)
    obs, info = env.reset(seed=0)
    assert info["url"] == "http://local.synth.test/"
    assert [link["text"] for link in info["links"]] == ["Second page"]
    x0, y0 = info["cursor"]
    # A nudge moves the cursor by the step (diagonals on both axes).
    info = env.step(_action(env, "move_right"))[4]
    assert info["cursor"] == (x0 + 10, y0)
    info = env.step(_action(env, "move_up_left"))[4]
    assert info["cursor"] == (x0, y0 - 10)
    # Scrolling reports the delta; scrolling back reports it negative.
    info = env.step(_action(env, "scroll_down"))[4]
    assert info["scroll_delta"] == (0, 120) and info["scroll"] == (0, 120)
    info = env.step(_action(env, "scroll_up"))[4]
    assert info["scroll_delta"] == (0, -120)
    # A drag over a sentence selects it; info carries it as a whole sentence.
    rects = env.unwrapped._chromium.page.evaluate(
        "() => window.__synth.textRects('The second sentence is the one to select.', '#text')"
    )
    fx, fy, _, fh = rects[0]
    lx, ly, lw, lh = rects[-1]
    _move_to(env, fx + 3, fy + fh / 2)
    info = env.step(_action(env, "press"))[4]
    assert info["mouse_held"]
    _move_to(env, lx + lw - 2, ly + lh / 2)
    info = env.step(_action(env, "release"))[4]
    assert not info["mouse_held"]
    assert "The second sentence is the one to select." in info["selection"]
    i = info["selection"].index("The second sentence is the one to select.")
    assert info["selection_cover"][i] > 0.8
    # Hovering a link reports it; clicking it navigates and reports the clicked element.
    rect = env.unwrapped.element_rect("#go")
    info = _move_to(env, rect[0] + rect[2] / 2, rect[1] + rect[3] / 2)
    assert info["hover_link"] == "http://local.synth.test/second.html"
    obs, reward, term, trunc, info = env.step(_action(env, "click"))
    assert info["navigated"] and info["novel_page"]
    assert info["url"] == "http://local.synth.test/second.html"
    assert info["clicked"]["text"] == "Second page" and info["clicked"]["tag"] == "a"
    assert info["clicked"]["rect"] == [round(v) for v in rect]
    assert reward == pytest.approx(0.2)  # a new page, default exploration weight


def test_zoomed_clip_gives_the_crop_of_the_full_shot(make_env, local_site):
    from synth.envs.common import draw_cursor, foveate

    env = make_env("BrowserEnv-Zoomed-v0", start_url=str(local_site), screenshot_format="png",
                   zoomed_clip=True, cursor_step=40)
    u = env.unwrapped
    obs, _ = env.reset(seed=0)
    names = ["move_up_left"] * 8 + ["scroll_down", "move_down_right"] * 3 + ["move_right"] * 12 + \
        ["move_down"] * 10 + ["scroll_down", "move_left", "press", "move_left", "release"]
    seen = set()
    for i, name in enumerate(names):
        if i:
            obs = env.step(_action(env, name))[0]
        full = u._capture(full=True)
        assert not u._frame_is_fovea and full.shape == (480, 640, 3)
        want = foveate(full, *u.cursor, 96, 96)
        draw_cursor(want, 48, 48, u._held)
        assert np.array_equal(obs, want), (i, name, u.cursor, u._scroll)
        seen.add((u.cursor[0] in (0, 639) or u.cursor[1] in (0, 479), u._scroll[1] > 0))
    assert (True, False) in seen and (True, True) in seen and (False, True) in seen  # edges, scrolled
    assert env.render().shape == (480, 640, 3)


def test_keys_type_into_the_focused_field(make_env):
    env = make_env("BrowserEnv-Form-L0-v0")
    obs, info = env.reset(seed=0)
    assert info["focus"] == {"tag": "input", "name": "name"}
    env.step(_action(env, "type:alice"))
    env.step(_action(env, "key:Backspace"))
    value = env.unwrapped._chromium.page.evaluate("() => document.querySelector('#name').value")
    assert value == "alic"
    env.step(_action(env, "key:Tab"))
    assert env.step(_action(env, "move_up"))[4]["focus"]["tag"] == "button"


def test_truncated_at_max_steps(make_env):
    env = make_env("BrowserEnv-v0", max_steps=3)
    env.reset(seed=0)
    flags = [env.step(0)[3] for _ in range(3)]
    assert flags == [False, False, True]


def test_reset_to_a_seen_page(make_env):
    env = make_env("BrowserEnv-v0")
    _, info = env.reset(seed=1)
    links = {link["href"] for link in info["links"]}
    _, info = env.reset(seed=2, options={"start": "seen"})
    assert info["url"] in links | {info["url"]} and info["url"] != "about:blank"
    assert info["url"].split("/")[2].endswith("synth.test")


# --------------------------------------------------------------------------- tasks and agents


@pytest.mark.parametrize(
    "env_id",
    ["BrowserEnv-Form-L0-v0", "BrowserEnv-Form-L2-v0", "BrowserEnv-Form-L4-v0",
     "BrowserEnv-Navigate-L2-v0", "BrowserEnv-Select-L2-v0"],
)
def test_scripted_agent_solves_task(make_env, env_id):
    env = make_env(env_id)
    result = run_episode(env, ScriptedAgent(env), seed=11)
    assert result["success"], result
    assert result["warnings"] == []


def test_form_success_is_checked_on_the_server(make_env):
    env = make_env("BrowserEnv-Form-L0-v0")
    _, info = env.reset(seed=0)
    env.step(_action(env, "key:Enter"))  # submit the empty field
    sub = env.unwrapped.server.submissions()
    assert sub and sub[-1].values == {"name": ""}
    _, info = env.reset(seed=0)
    env.step(_action(env, "type:alice"))
    obs, reward, term, trunc, info = env.step(_action(env, "key:Enter"))
    assert term and info["is_success"] and reward == 1.0
    assert info["url"].endswith(f"/done/{info['goal']['form_id']}")


def test_random_agent_runs_hundreds_of_steps_without_crashing(make_env):
    env = make_env("BrowserEnv-v0", max_steps=100)
    agent = RandomAgent(env, seed=0)
    for seed in range(2):
        result = run_episode(env, agent, seed=seed)
        assert result["steps"] == 100 and result["warnings"] == []
    absolute = make_env("BrowserEnv-Absolute-v0", max_steps=50)
    assert run_episode(absolute, RandomAgent(absolute, seed=1), seed=0)["warnings"] == []


# --------------------------------------------------------------------------- safety


def test_page_cannot_reach_out(make_env, local_site):
    env = make_env("BrowserEnv-v0", start_url=str(local_site / "leak.html"))
    _, info = env.reset(seed=0)
    page = env.unwrapped._chromium.page
    outcomes = page.evaluate(
        """async () => {
          const out = [];
          for (const u of ['http://example.com/', 'http://1.1.1.1/', 'https://127.0.0.2:9/x',
                           'file:///etc/passwd']) {
            try { await fetch(u, {mode: 'no-cors'}); out.push('reached ' + u); }
            catch (e) { out.push('failed'); }
          }
          return out;
        }"""
    )
    assert outcomes == ["failed"] * 4
    info = env.step(0)[4]
    assert info["blocked_requests"] >= 3
    assert any("example.com" in u for u in info["blocked_urls"])
    assert any("1.1.1.1" in u for u in info["blocked_urls"])
    # Navigating to a file outside the served folder is blocked too.
    with pytest.raises(Exception, match="ERR_BLOCKED_BY_CLIENT"):
        page.goto("file:///etc/hostname")


def test_instances_are_isolated(make_env):
    a = make_env("BrowserEnv-v0").unwrapped
    b = make_env("BrowserEnv-v0").unwrapped
    assert a.server.port != b.server.port
    assert a.profile_dir != b.profile_dir
    assert not set(a.browser_pids) & set(b.browser_pids)
    _, ia = a.reset(seed=0)
    _, ib = b.reset(seed=0)
    assert ia["novel_domain"] and ib["novel_domain"]  # b did not inherit a's history
    _, ia2 = a.reset(seed=0)
    assert not ia2["novel_domain"]


# --------------------------------------------------------------------------- faults


def test_killed_browser_is_restarted_within_the_step(make_env):
    env = make_env("BrowserEnv-Form-L0-v0")
    env.reset(seed=0)
    old = set(env.unwrapped.browser_pids)
    env.unwrapped.kill_browser()
    obs, reward, term, trunc, info = env.step(_action(env, "move_up"))
    assert "browser restarted" in info["warning"] and info["restarts"] == 1
    assert obs.shape == (96, 96, 3)
    assert not set(env.unwrapped.browser_pids) & old
    assert info["url"].startswith("http://tasks.synth.test/form/")
    assert env.step(0)[4]["warning"] == ""
    # and the env still works: reset and solve
    assert run_episode(env, ScriptedAgent(env), seed=1)["success"]


def test_killed_browser_is_restarted_within_reset(make_env):
    env = make_env("BrowserEnv-v0")
    env.reset(seed=0)
    env.unwrapped.kill_browser()
    _, info = env.reset(seed=1)
    assert "browser restarted" in info["warning"]


def test_hung_page_times_out_and_restarts(make_env, local_site):
    env = make_env("BrowserEnv-v0", start_url=str(local_site / "hang.html"), step_timeout_s=2.0)
    env.reset(seed=0)
    rect = env.unwrapped.element_rect("#b")
    _move_to(env, rect[0] + rect[2] / 2, rect[1] + rect[3] / 2)
    t = time.monotonic()
    info = env.step(_action(env, "click"))[4]
    assert time.monotonic() - t < 2.0 + 15
    assert "step_timeout_s" in info["warning"] or "browser restarted" in info["warning"]


# --------------------------------------------------------------------------- no leftovers


def test_close_leaves_no_process():
    before = chromium_pids()
    env = gym.make("BrowserEnv-v0")
    env.reset(seed=0)
    profile = _track(env.unwrapped.profile_dir)
    assert len(profile_pids(profile)) >= 3  # browser, helpers, watchdog
    # The leak check sees the instance's helpers too (their command lines name the profile).
    assert len(chromium_pids() - before) == len(profile_pids(profile)) - 1  # not the watchdog
    env.close()
    env.close()  # twice is fine
    assert profile_pids(profile) == []
    assert chromium_pids() - before == set()
    assert not os.path.exists(profile)


def test_garbage_collected_env_leaves_no_process():
    before = chromium_pids()
    def start_and_drop() -> str:
        # In its own frame: Playwright inspects the caller's stack, and CPython 3.11 then
        # keeps a snapshot of that frame's locals (the env) alive until the frame ends.
        env = gym.make("BrowserEnv-v0")
        env.reset(seed=0)
        refs.append(weakref.ref(env.unwrapped))
        profile = _track(env.unwrapped.profile_dir)
        assert profile_pids(profile)  # running now
        return profile

    refs = []
    profile = start_and_drop()
    gc.collect()
    assert refs[0]() is None, "the env was not garbage-collected"
    deadline = time.monotonic() + 60  # the event is their exit; the bound only catches a leak, on a busy machine too
    while profile_pids(profile) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert profile_pids(profile) == []
    assert chromium_pids() - before == set()


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM], ids=["sigkill", "sigterm"])
def test_killed_parent_leaves_no_process(sig):
    """Chromium, its helpers, the Playwright driver and the watchdog (the owner's whole tree) end after the
    owner's SIGKILL or SIGTERM, and the profile folder is removed."""
    script = textwrap.dedent(
        """
        import sys, time, gymnasium as gym, synth.envs
        env = gym.make("BrowserEnv-v0")
        env.reset(seed=0)
        print(env.unwrapped.profile_dir, flush=True)
        time.sleep(120)
        """
    )
    before = chromium_pids()
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    tree = {}
    try:
        profile = _track(proc.stdout.readline().strip())
        assert profile and profile_pids(profile)
        tree = process_tree(proc.pid)
        assert set(profile_pids(profile)) <= set(tree)  # the browser's processes are the owner's descendants
        proc.send_signal(sig)
        proc.wait(timeout=60)
        assert wait_gone(tree, 30) == []  # the bound only ends a failing test
        assert profile_pids(profile) == []
        assert chromium_pids() - before == set()
        deadline = time.monotonic() + 30
        while os.path.exists(profile) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not os.path.exists(profile)
    finally:
        proc.kill()
        for pid in running({**tree, **process_tree(proc.pid)}):  # nothing left running if the test fails
            os.kill(pid, signal.SIGKILL)


# --------------------------------------------------------------------------- vector envs


def test_async_vector_env_runs_instances_side_by_side():
    from gymnasium.vector import AsyncVectorEnv

    before = chromium_pids()
    venv = AsyncVectorEnv([lambda: gym.make("BrowserEnv-Form-L0-v0") for _ in range(2)])
    try:
        obs, infos = venv.reset(seed=[1, 2])
        assert obs.shape == (2, 96, 96, 3) and obs.dtype == np.uint8
        assert all(u.startswith("http://tasks.synth.test/form/") for u in infos["url"])
        for _ in range(5):
            obs, rew, term, trunc, infos = venv.step(venv.action_space.sample())
        assert obs.shape == (2, 96, 96, 3)
        assert infos["restarts"].tolist() == [0, 0]
    finally:
        venv.close(terminate=True)
    deadline = time.monotonic() + 60  # the event is their exit; the bound only catches a leak, on a busy machine too
    while chromium_pids() - before and time.monotonic() < deadline:
        time.sleep(0.1)
    assert chromium_pids() - before == set()
