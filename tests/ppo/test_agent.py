"""synth.PPO, the public training API over the shared graph trainer, on real MiniGrid envs at tiny budgets."""

import numpy as np
import pytest
import torch

import synth
from synth.nets.student import load_student
from synth.nets.policy import PolicyNet, RouterNet
from synth.ppo.agent import _Folder
from synth.ppo.config import PPOConfig
from synth.ppo.trainer import GraphPPO
from synth.ppo.pools import load_routed
from synth.envs.makers import make_task_env

ENV = "Empty-5x5"
TINY = dict(n_envs=2, n_steps=32, batch_size=32, n_epochs=1, seed=0)


def _params(model) -> list[torch.Tensor]:
    nets = ([model.router] if model.router is not None else []) + model.units
    return [p.detach().clone() for net in nets for p in net.parameters()]


def test_learn_advances_its_own_counters_in_whole_updates():
    with synth.PPO("cnn", ENV, k=2, horizon=4, **TINY) as model:
        assert model.learn(100) is model
        assert (model.num_timesteps, model.num_updates, len(model.curve)) == (128, 2, 2)  # 100 rounded up to 2 x 64
        model.learn(64, log_interval=5)
        assert (model.num_timesteps, model.num_updates) == (192, 3)
        assert [row["steps"] for row in model.curve] == [64, 128, 192]  # the last update of a learn always logs
        assert {"train_success", "loss_router", "unit0/approx_kl", "router/usage1"} <= set(model.last_stats)


def test_learn_is_the_trainers_own_loop():
    """learn() runs GraphPPO's collect/update exactly: the same parameters as the loop written by hand."""
    torch.manual_seed(0)
    router, units = RouterNet("cnn", (7, 7, 3), 2), [PolicyNet("cnn", (7, 7, 3), 7) for _ in range(2)]
    state = ({k: v.clone() for k, v in router.state_dict().items()}, [u.state_dict() for u in units])
    model = synth.PPO((router, units), ENV, horizon=3, **TINY)
    model.learn(128)
    model.close()
    router.load_state_dict(state[0])
    for u, s in zip(units, state[1]):
        u.load_state_dict(s)
    tr = GraphPPO(router, units, lambda i: make_task_env(ENV, None), PPOConfig(env_workers=0, **TINY), 3)
    for _ in range(2):
        tr.update(tr.collect())
    tr.close()
    nets = [p.detach() for net in [router, *units] for p in net.parameters()]
    assert all(torch.equal(a, b) for a, b in zip(_params(model), nets))


@pytest.mark.parametrize("method, top_k, unit_rows", [("soft", 2, 3.0), ("topk", 2, 2.0)])
def test_forward_counters_of_a_mixture(method, top_k, unit_rows):
    """A mixture forwards every step through its router and through K (soft) or top_k units."""
    with synth.PPO("cnn", ENV, method=method, k=3, top_k=top_k, **TINY) as model:
        model.learn(64)
        assert model.last_stats["unit_forwards_per_step"] == unit_rows
        assert model.last_stats["router_forwards_per_step"] == 1.0


def test_save_load_predict_and_go_on(tmp_path):
    with synth.PPO("cnn", ENV, k=2, horizon=4, **TINY) as model:
        model.learn(64)
        model.save(tmp_path / "m")
        obs = np.stack([make_task_env(ENV, None).reset(seed=s)[0] for s in range(5)])
        before, _ = model.predict(obs, deterministic=True)
    loaded = synth.PPO.load(tmp_path / "m", env=ENV)
    assert all(torch.equal(a, b) for a, b in zip(_params(model), _params(loaded)))
    assert np.array_equal(loaded.predict(obs, deterministic=True)[0], before)
    assert loaded.num_timesteps == 64
    loaded.learn(64)
    assert (loaded.num_timesteps, loaded.num_updates, len(loaded.curve)) == (128, 2, 2)
    loaded.close()
    router, units, meta = load_student(_Folder(tmp_path / "m"))  # what every student-reading stage reads
    assert meta["k"] == 2 and meta["horizon"] == 4 and router is not None
    assert load_routed(_Folder(tmp_path / "m")).method == "hard"


def test_predict_state_carries_the_open_call():
    """Under hard routing with H=3 the unit called stays committed for 3 predicts, then the router calls
    again; episode_start starts a new session."""
    model = synth.PPO("cnn", ENV, k=2, horizon=3, **TINY)
    env = make_task_env(ENV, None)
    obs, _ = env.reset(seed=0)
    action, state = model.predict(obs)
    assert isinstance(action, int) and len(state) == 1
    for steps in (1, 2):
        assert state[0].stack[-1].steps == steps - 1
        obs, *_ = env.step(action)
        action, state = model.predict(obs, state)
    assert len(state[0].trace) == 2  # root + one call
    obs, *_ = env.step(action)
    _, state = model.predict(obs, state)
    assert len(state[0].trace) == 3 and state[0].trace[1].ended == "forced"
    _, fresh = model.predict(obs, state, episode_start=[True])
    assert fresh[0] is not state[0] and len(fresh[0].trace) == 2


def test_callbacks_checkpoint_evaluate_and_resume_exactly(tmp_path):
    """EvalCallback adds eval_* at each crossing of eval_freq; CheckpointCallback writes loadable models;
    a run stopped after 2 updates and resumed from ResumeCallback's file ends as the run never stopped."""
    whole = synth.PPO("cnn", ENV, k=2, horizon=3, tensorboard_log=tmp_path / "tb", **TINY)
    ev = synth.EvalCallback(ENV, eval_freq=128, n_eval_episodes=2)
    ck = synth.CheckpointCallback(2, tmp_path / "ck")
    whole.learn(256, callback=[ev, ck])
    whole.close()
    assert [s for s, _, _ in ev.evaluations] == [128, 256]
    assert ["eval_return" in row for row in whole.curve] == [False, True, False, True]
    assert [p.name for p in ck.saved] == ["graph_ppo_128_steps", "graph_ppo_256_steps"]
    assert synth.PPO.load(ck.saved[0]).num_timesteps == 128
    assert list((tmp_path / "tb" / "GraphPPO").glob("events.out.tfevents.*"))

    first = synth.PPO("cnn", ENV, k=2, horizon=3, **TINY)
    first.learn(128, callback=synth.ResumeCallback(tmp_path / "state.pt", 2))
    first.close()
    second = synth.PPO("cnn", ENV, k=2, horizon=3, **TINY)
    from synth.artifacts import load_state_dict

    assert second.set_training_state(load_state_dict(tmp_path / "state.pt"))
    second.learn(128)
    second.close()
    assert all(torch.equal(a, b) for a, b in zip(_params(whole), _params(second)))
    assert second.curve[-1]["train_return"] == whole.curve[-1]["train_return"]


def test_bad_arguments_are_one_clear_error():
    import gymnasium as gym

    with pytest.raises(TypeError, match="unexpected hyperparameter 'n_step'.*Did you mean: `n_steps`"):
        synth.PPO("cnn", ENV, n_step=8)
    with pytest.raises(ValueError, match="Box observation space and a Discrete action space; the env has Dict"):
        synth.PPO("cnn", lambda: gym.make("MiniGrid-Empty-5x5-v0"))
    with pytest.raises(ValueError, match="policy: expected cnn, mlp, nature.*Did you mean: `cnn`"):
        synth.PPO("cnnn", ENV)
    with pytest.raises(ValueError, match="method 'soft' mixes units through a router"):
        synth.PPO("cnn", ENV, k=1, method="soft")
    with pytest.raises(ValueError, match="needs its env, to know the observation shape"):
        synth.PPO((None, [PolicyNet("cnn", (7, 7, 3), 7)]))


def test_a_vector_env_with_an_mlp(tmp_path):
    """Any Gymnasium env with a Box observation and Discrete actions: CartPole with MLP units (its graph
    refused on an env of other observations)."""
    with synth.PPO("mlp", "CartPole-v1", k=2, horizon=5, **TINY) as model:
        model.learn(64)
        m = model.evaluate(n_episodes=2, max_steps=50)
        model.save(tmp_path / "cartpole")
    assert m["episodes"] == 2 and 1 <= m["length_mean"] <= 50
    with pytest.raises(ValueError, match=r"the env has observations of shape \(7, 7, 3\) and 7 actions; the graph "
                                         r"takes \(4,\) and 2"):
        synth.PPO.load(tmp_path / "cartpole", env=ENV)
