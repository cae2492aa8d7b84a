"""The exploration reward on hand-made page events: what each step of an episode earns.

The events are what the instrumentation's ``drain()`` reports (url, scroll, selection); they
go through the env's own absorption and judgement, the code ``reset()`` and ``step()`` run
after their browser exchange, so every novelty rule is pinned without timing noise. The env
is real (its server runs) but its Chromium never starts; making one still needs Chromium
installed, hence the ``browser`` mark. The task's reward hook is also tested alone, with
thresholds other than the defaults.
"""

from __future__ import annotations

import pytest

from synth.envs.browser import BrowserEnv
from synth.envs.browser.tasks import Outcome, make_task

LONG = "The river keeps the town between its two old bridges."
LONG2 = "A second sentence, long enough to be worth a reward."
LONG3 = "A third sentence that is only grazed by the selection."
SHORT = "Too short."


def drain(url: str, y: int = 0, selected: tuple[tuple[str, float], ...] = ()) -> dict:
    """One drain as ``instrument.js`` reports it: the page, its scroll, its selection."""
    return {
        "url": url,
        "scroll": [0, y],
        "scrollDelta": [0, 0],
        "selection": {
            "text": " ".join(text for text, _ in selected),
            "sentences": [{"text": text, "covered": cover} for text, cover in selected],
        },
        "links": None,
        "hover": None,
        "focus": None,
    }


class Episodes:
    """Drive a BrowserEnv's event handling as reset() and step() do, without the browser."""

    def __init__(self, env: BrowserEnv):
        self.env = env

    def reset(self, start: dict) -> dict:
        self.env._reset_episode_state()
        return self.env._open([start])

    def step(self, d: dict) -> tuple[float, dict]:
        reward, _, info = self.env._judge([d], navigated=True)
        return reward, info


@pytest.fixture
def explore():
    env = BrowserEnv(task="explore")
    yield Episodes(env)
    env.close()


NEWS, WIKI, SHOP = "http://news.synth.test", "http://wiki.synth.test", "http://shop.synth.test"

# (events of the step, reward with the default weights: domain 1.0, page 0.2, scroll 0.02,
# selection 0.1; min_scroll_px 100, min_selection_chars 20)
FIRST_EPISODE = [
    (drain(f"{NEWS}/p/1"), 0.2),  # a new page on the start domain
    (drain(f"{WIKI}/"), 1.2),  # a new domain and a new page
    (drain(f"{NEWS}/"), 0.0),  # back to the start page: nothing new
    (drain(f"{NEWS}/", y=150), 0.02),  # 150 px past the deepest point (0)
    (drain(f"{NEWS}/", y=200), 0.0),  # only 50 px past the deepest point (150)
    (drain(f"{NEWS}/", y=250), 0.02),  # 100 px past it
    (drain(f"{NEWS}/p/1", y=100), 0.02),  # depth is per page: /p/1 was at 0
    (drain(f"{NEWS}/p/1", y=100, selected=((LONG, 0.6),)), 0.1),  # a sentence, over half covered
    (drain(f"{NEWS}/p/1", y=100, selected=((LONG, 0.6),)), 0.0),  # the same sentence again
    # one more sentence counts; a short one and one under half covered do not
    (drain(f"{NEWS}/p/1", y=100, selected=((LONG, 0.6), (LONG2, 0.5), (SHORT, 1.0), (LONG3, 0.4))), 0.1),
    (drain("chrome-error://chromewebdata/"), 0.0),  # not a web page: no novelty reward
    (drain(f"{SHOP}/p/2"), 1.2),
]

# A second episode of the same instance: pages, depths and sentences are forgotten, domains
# are not (a domain earns once per instance).
SECOND_EPISODE = [
    (drain(f"{NEWS}/"), 0.2),
    (drain(f"{NEWS}/", y=150), 0.02),
    (drain(f"{NEWS}/", y=150, selected=((LONG, 1.0),)), 0.1),
    (drain(f"{WIKI}/"), 0.2),
]


@pytest.mark.browser
def test_exploration_reward_of_each_step(explore):
    info = explore.reset(drain(f"{NEWS}/"))
    assert info["novel_page"] and info["reward_terms"] == dict.fromkeys(
        ("domain", "page", "scroll", "selection", "task"), 0.0
    )
    rewards = [explore.step(d)[0] for d, _ in FIRST_EPISODE]
    assert rewards == pytest.approx([r for _, r in FIRST_EPISODE])
    explore.reset(drain(f"{NEWS}/p/1"))
    rewards = [explore.step(d)[0] for d, _ in SECOND_EPISODE]
    assert rewards == pytest.approx([r for _, r in SECOND_EPISODE])


@pytest.mark.browser
def test_reward_terms_and_info_agree(explore):
    explore.reset(drain(f"{NEWS}/"))
    reward, info = explore.step(drain(f"{WIKI}/", y=120, selected=((LONG, 0.9), (LONG2, 0.9))))
    assert info["reward_terms"] == {"domain": 1.0, "page": 1.0, "scroll": 1.0, "selection": 2.0, "task": 0.0}
    assert reward == pytest.approx(1.0 + 0.2 + 0.02 + 0.2)
    reward, info = explore.step(drain("chrome-error://chromewebdata/"))
    # the info says the host is new, but only web pages earn novelty
    assert info["novel_domain"] and not info["novel_page"] and reward == 0.0


@pytest.mark.browser
def test_reward_weights_override_the_defaults():
    env = BrowserEnv(task="explore", reward_weights={"page": 1.0, "domain": 0.0})
    try:
        episodes = Episodes(env)
        episodes.reset(drain(f"{NEWS}/"))
        assert episodes.step(drain(f"{WIKI}/"))[0] == pytest.approx(1.0)
    finally:
        env.close()


def _info(url: str, depth: int = 0, selected: tuple[tuple[str, float], ...] = (), **novelty) -> dict:
    """The fields of a step's info that the reward reads."""
    return {
        "url": url,
        "novel_domain": novelty.get("domain", False),
        "novel_page": novelty.get("page", False),
        "scroll": (0, depth),
        "selection": [text for text, _ in selected],
        "selection_cover": [cover for _, cover in selected],
    }


def test_task_computes_the_terms_with_its_thresholds():
    # no browser: the task alone, with thresholds other than the defaults
    task = make_task("form", 0, min_scroll_px=50, min_selection_chars=5)
    page = "http://a.synth.test/p/1"
    task.begin(_info(page, depth=80, selected=(("Seven.", 1.0),)))  # the start page is the baseline
    terms = task.reward(_info(page, depth=120, selected=(("Seven.", 1.0),)), Outcome())
    assert terms == {"domain": 0.0, "page": 0.0, "scroll": 0.0, "selection": 0.0, "task": 0.0}
    terms = task.reward(_info(page, depth=130, selected=(("Short", 1.0), ("Tiny", 1.0)), page=True),
                        Outcome(reward=1.0, terminated=True, success=True))
    assert terms == {"domain": 0.0, "page": 1.0, "scroll": 1.0, "selection": 1.0, "task": 1.0}
    assert task.reward(_info("file:///x", domain=True), Outcome())["domain"] == 0.0
    assert task.reward(_info("https://b.synth.test/", domain=True), Outcome())["domain"] == 1.0
    task.begin(_info(page))  # a new episode forgets depths and sentences
    terms = task.reward(_info(page, depth=50, selected=(("Seven.", 0.5),)), Outcome())
    assert terms["scroll"] == terms["selection"] == 1.0
