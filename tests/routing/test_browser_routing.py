"""Route 2 on BrowserEnv: labelled states from a real Chromium, activation shares, forced returns in
field -> submit sequences, and the browser_agents / route / route_labels stages at a tiny budget."""

import gymnasium as gym
import numpy as np
import pytest

import synth.envs  # noqa: F401  (registers the ids)
from synth.envs.browser.agents import ScriptedAgent, run_episode
from synth.envs.browser_frames import LabelledStates
from synth.pipeline.runner import load_pipeline, run_pipeline
from synth.routing.labels import activation_shares, field_submit_sequences, interrupted, label_table


def test_activation_shares_and_label_table_by_hand():
    units = np.array([0, 0, 1, 2, 2, 2])
    text = np.array([1, 1, 0, 0, 0, 1], bool)
    assert activation_shares(units, text, 3).tolist() == pytest.approx([2 / 3, 0, 1 / 3])
    assert activation_shares(units, np.zeros(6, bool), 3).tolist() == [0, 0, 0]
    table = label_table(units, {"text_focus": text}, 3)["text_focus"]
    assert (table["states"], table["top_unit"]) == (3, 0)
    assert table["top_share"] == pytest.approx(2 / 3) and table["top_overall_share"] == pytest.approx(2 / 6)


def test_field_submit_sequence_and_interruption_by_hand():
    actions = ["move_up", "click", "type:alice", "move_down", "move_down", "click"]
    focus = [False, False, True, True, True, True]
    assert field_submit_sequences(actions, focus, terminated=True) == [(2, 5)]
    assert field_submit_sequences(actions, focus, terminated=False) == []  # truncated: nothing was submitted
    assert field_submit_sequences(actions, [False] * 6, terminated=True) == []  # typed into no text field
    # H=3 calls start at 0, 3: the boundary at 3 falls between typing (2) and submitting (5)
    assert interrupted((2, 5), [0, 3]) and not interrupted((2, 5), [0, 6]) and interrupted((2, 5), [0, 5])
    assert not interrupted((2, 5), [0, 2])  # the call that typed started at the typing step


@pytest.mark.browser
def test_labels_follow_the_scripted_agent_through_a_two_page_form():
    env = LabelledStates(gym.make("synth/BrowserEnv-Form-L4-Frames-v0"))
    try:
        assert env.observation_space.shape == (3, 96, 96)
        r = run_episode(env, ScriptedAgent(env), seed=3)
        states, actions = env.states, env.actions
    finally:
        env.close()
    assert r["success"] and len(states) == len(actions) + 1
    typed = [t for t, a in enumerate(actions) if a.startswith("type:")]
    assert len(typed) == 2 and all(states[t]["text_focus"] for t in typed)  # one text field a page
    clicks = [t for t, a in enumerate(actions) if a == "click" and states[t]["over_submit"]]
    assert len(clicks) == 2  # page 1's submit and the final one, each clicked with the cursor on it
    assert not states[clicks[0]]["page2"] and states[clicks[0] + 1]["page2"] and states[clicks[1]]["page2"]
    assert states[0]["page"] == 0 and states[-1]["page"] == -1  # the last page is the server's reply


TINY = """\
seed: 0
stages:
  agents: {stage: browser_agents, env_id: synth/BrowserEnv-Form-L0-Frames-v0, random_episodes: 2, scripted_episodes: 1}
  route_hard: {stage: route, method: hard, env_id: synth/BrowserEnv-Form-L0-Frames-v0, architecture: nature,
    total_timesteps: 32, n_envs: 1, n_steps: 32, batch_size: 16, n_epochs: 1, eval_episodes: 0, checkpoint_every: 1, horizon: 3}
  labels: {stage: route_labels, inputs: {policy: route_hard}, episodes: 2, probe_env_id: synth/BrowserEnv-Form-L0-Frames-v0,
    probe_episodes: 1}
  route_ret: {stage: route, method: hard, k_min: 1, env_id: synth/BrowserEnv-Form-L0-Frames-v0, architecture: nature,
    total_timesteps: 32, n_envs: 1, n_steps: 32, batch_size: 16, n_epochs: 1, eval_episodes: 0, checkpoint_every: 1, horizon: 3}
  labels_ret: {stage: route_labels, inputs: {policy: route_ret}, episodes: 2, probe_env_id: null}
"""


@pytest.mark.slow
@pytest.mark.browser
def test_tiny_route_labels_pipeline(tmp_path):
    path = tmp_path / "tiny.yaml"
    path.write_text(TINY)
    runs = run_pipeline(load_pipeline(str(path), root=str(tmp_path / "runs")), quiet=True)
    agents = runs["agents"].metrics
    assert agents["scripted_success_pct"] == 100.0 and agents["level"] == 0 and agents["random_episodes"] == 2
    m = runs["labels"].metrics
    assert m["k"] == 6 and m["horizon"] == 3 and m["episodes"] == 2
    own = m["own"]
    assert set(own) == {"text_focus", "over_submit", "page2"}
    # level 0 autofocuses its text field: the first state of every episode is a text-focus state
    assert own["text_focus"]["states"] >= 2 and sum(own["text_focus"]["shares"]) == pytest.approx(1.0)
    assert own["page2"]["states"] == 0  # a one-page form has no page 2
    probe = m["probe"]  # the scripted agent types, moves to the submit button and clicks it
    assert probe["over_submit"]["states"] >= 1 and probe["text_focus"]["states"] >= 1
    assert m["sequences"] >= 0 and m["interrupted"] <= m["sequences"]
    # the route run's own states file has one row a step with the acting unit and the labels
    import pandas as pd

    states = pd.read_csv(runs["labels"].file("states.csv"))
    assert len(states) == m["steps"] and states.unit.between(0, 5).all() and states.call_start.iloc[0]
    assert m["k_min"] == 3 and m["chosen_calls"] == 0 and m["interrupted_chosen"] == 0  # fixed commitment
    # learned returns (k_min=1 < k_max=3): the units' return heads run in the executor; an untrained head
    # (p ~ 0.5, sampled) returns early in some calls, and every call ends forced, returned or with its episode
    r = runs["labels_ret"].metrics
    assert r["k_min"] == 1 and r["horizon"] == 3 and "probe" not in r
    assert r["chosen_calls"] > 0 and r["interrupted_forced"] + r["interrupted_chosen"] <= r["interrupted"]
