"""A neural teacher on BrowserEnv and its rollouts (route 1 on BrowserEnv, beyond the chapter).

`browser_teacher` clones the form expert (:class:`~synth.envs.browser.agents.FormExpert`, privileged: it
reads the page, then acts with the ordinary actions, from any state) into the chapter's pixel CNN on the
zoomed frames, runs DAgger (the learner acts, the expert labels the states it visits, cloning goes on
over the aggregated frames: the cure for compounding errors off the demonstrated states), refines it with PPO
(the shared trainer, :class:`~synth.ppo.trainer.GraphPPO`, as a one-unit graph) and evaluates it
greedy and sampled. It writes ``student.pt`` / ``student.json`` (a monolithic student, so the synthesis
stages read it as they read any network) and the metrics the Table 5.4 analogue's teacher row reads.
`browser_rollouts` rolls it out and stores D (``rollouts.npz``: the arrays of the MiniGrid rollouts that
the regimes, distillation and monolithic stages read, plus every state's labels from ``info``: focus,
what the cursor is over, form page, typing).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pandas as pd
import torch
import torch.nn.functional as F

from synth import numerics
from synth.artifacts import save_json, save_npz
from synth.nets.student import load_student, save_student
from synth.nets.policy import PolicyNet
from synth.envs.browser_frames import LabelledStates
from synth.pipeline.registry import StageContext, report_section, stage, summary
from synth.pipeline.store import Run
from synth.ppo.agent import PPO
from synth.report.context import ReportContext, short_key
from synth.teacher.browser_config import BrowserRolloutsConfig, BrowserTeacherConfig
from synth.teacher.core import EVALUATION_SEED, HELD_OUT_SEED

DEMO_SEED = 4_000_000
DAGGER_SEED = 4_500_000
#: Codes of the categorical labels stored in ``rollouts.npz``.
CURSOR_OVER = ("none", "field", "submit")
FOCUS = ("none", "text", "checkbox", "select")


def _demos(env: LabelledStates, episodes: int, seed: int) -> tuple[np.ndarray, np.ndarray, float]:
    """(frames as uint8, actions) of the expert's own episodes and its success rate."""
    from synth.envs.browser.agents import FormExpert, run_episode

    agent, frames, actions, ok = FormExpert(env), [], [], []
    for i in range(episodes):
        obs_ep, act_ep = [], []
        r = run_episode(env, agent, seed=DEMO_SEED + seed * 10_000 + i,
                        on_step=lambda o, info, a, rew: (obs_ep.append(_to_uint8(o)), act_ep.append(a)))
        frames += obs_ep[:-1]
        actions += [int(a) for a in act_ep[1:]]
        ok.append(r["success"])
    return np.stack(frames), np.asarray(actions, np.int64), float(np.mean(ok))


def _to_uint8(obs) -> np.ndarray:
    """A [0, 1] float frame (BrowserEnv's uint8 pixels / 255) back to its uint8 pixels, exactly."""
    return np.rint(np.asarray(obs, np.float32) * 255).astype(np.uint8)


@torch.no_grad()
def dagger_rollouts(net: PolicyNet, env: LabelledStates, episodes: int, greedy: bool, seed: int,
                    beta: float = 0.0):
    """DAgger's data (Ross et al. 2011): at each step the form expert's action is taken with probability
    ``beta``, else the learner ``net``'s (greedy or sampled); the expert labels every visited state with its
    own action. Returns (frames as uint8, expert actions, success rate of the mixture, share of steps where
    the learner's action was the expert's)."""
    from synth.envs.browser.agents import FormExpert

    expert, rng = FormExpert(env), np.random.default_rng(seed)
    frames, labels, agree, ok = [], [], [], []
    for i in range(episodes):
        obs, info = env.reset(seed=seed + i)
        done = False
        while not done:
            label = int(expert.act(obs, info))
            probs = torch.softmax(net(torch.as_tensor(np.asarray(obs))[None]), -1)[0].numpy().astype(np.float64)
            action = int(probs.argmax()) if greedy else int(rng.choice(len(probs), p=probs / probs.sum()))
            frames.append(_to_uint8(obs))
            labels.append(label)
            agree.append(action == label)
            if beta > 0 and rng.random() < beta:
                action = label
            obs, _, terminated, truncated, info = env.step(action)
            done = terminated or truncated
        ok.append(bool(info.get("is_success", False)))
    return np.stack(frames), np.asarray(labels, np.int64), float(np.mean(ok)), float(np.mean(agree))


def behaviour_clone(net: PolicyNet, obs: np.ndarray, actions: np.ndarray, epochs: int, batch_size: int,
                    lr: float, seed: int) -> float:
    """Cross-entropy of ``net``'s action logits on (obs, action) pairs; returns the final training accuracy.
    uint8 frames are scaled to [0, 1] a minibatch at a time (the aggregated DAgger data stays small)."""
    gen = torch.Generator().manual_seed(seed)
    opt = numerics.adam(net.parameters(), lr=lr)
    x, y = torch.as_tensor(obs), torch.as_tensor(actions)

    def frames(idx):
        return x[idx].float() / 255 if x.dtype == torch.uint8 else x[idx]

    for _ in range(epochs):
        for idx in torch.randperm(len(x), generator=gen).split(batch_size):
            loss = F.cross_entropy(net(frames(idx)), y[idx])
            opt.zero_grad()
            loss.backward()
            opt.step()
    with torch.no_grad():
        hits = sum(int((net(frames(idx)).argmax(-1) == y[idx]).sum()) for idx in torch.arange(len(x)).split(256))
    return hits / len(x)


@torch.no_grad()
def policy_episodes(net: PolicyNet, env: gym.Env, episodes: int, greedy: bool, seed: int, record: bool = False):
    """Episodes of ``net`` alone: per-episode (return, length, success) and, with ``record``, per-step arrays
    (obs, action, reward, probs, hidden, the state's labels when ``env`` is :class:`LabelledStates`)."""
    rng = np.random.default_rng(seed)
    summary_rows, steps = [], []
    for i in range(episodes):
        ep_seed = seed + i
        obs, info = env.reset(seed=ep_seed)
        total, t, done = 0.0, 0, False
        while not done:
            x = torch.as_tensor(np.asarray(obs))[None]
            hidden = net.encoder(x)
            probs = torch.softmax(net.pi(hidden), -1)[0].numpy().astype(np.float64)
            action = int(probs.argmax()) if greedy else int(rng.choice(len(probs), p=probs / probs.sum()))
            next_obs, reward, terminated, truncated, info = env.step(action)
            if record:
                steps.append({"obs": np.asarray(obs, np.float16), "action": action, "reward": float(reward),
                              "probs": probs.astype(np.float32), "hidden": hidden[0].numpy(), "episode": i,
                              "step": t})
            obs, total, t = next_obs, total + float(reward), t + 1
            done = terminated or truncated
        summary_rows.append({"episode": i, "seed": ep_seed, "return": total, "length": t,
                             "success": bool(info.get("is_success", total > 0))})
    return summary_rows, steps


@stage("browser_teacher", config=BrowserTeacherConfig, inputs=(), version="1", headline="success_sampled")
def browser_teacher(ctx: StageContext) -> dict:
    """Clone the form expert into the chapter's pixel CNN, DAgger, refine with PPO, evaluate greedy and sampled."""
    cfg: BrowserTeacherConfig = ctx.config
    torch.set_num_threads(1)
    torch.manual_seed(cfg.seed)
    env = LabelledStates(gym.make(cfg.env_id))
    try:
        obs, actions, demo_success = _demos(env, cfg.demo_episodes, cfg.seed)
    finally:
        env.close()
    n_actions = int(env.action_space.n)
    net = PolicyNet(cfg.architecture, tuple(obs.shape[1:]), n_actions)
    bc_accuracy = behaviour_clone(net, obs, actions, cfg.bc_epochs, cfg.bc_batch_size, cfg.bc_learning_rate, cfg.seed)
    demo_frames = int(len(obs))
    dagger = []
    if cfg.dagger_iterations:
        env = LabelledStates(gym.make(cfg.env_id))
        try:
            for it in range(1, cfg.dagger_iterations + 1):
                beta = cfg.dagger_beta ** it
                new_obs, new_act, learner_success, agreement = dagger_rollouts(
                    net, env, cfg.dagger_episodes, cfg.dagger_mode == "greedy",
                    DAGGER_SEED + cfg.seed * 100_000 + it * 1_000, beta)
                obs, actions = np.concatenate([obs, new_obs]), np.concatenate([actions, new_act])
                acc = behaviour_clone(net, obs, actions, cfg.dagger_epochs, cfg.bc_batch_size, cfg.bc_learning_rate,
                                      cfg.seed + it)
                dagger.append({"iteration": it, "beta": beta, "learner_success": learner_success,
                               "expert_agreement": agreement,
                               "new_frames": int(len(new_obs)), "frames": int(len(obs)), "train_accuracy": acc})
                ctx.log.info(f"DAgger iteration {it}: learner success {learner_success:.0%} over {cfg.dagger_episodes} "
                        f"episodes, agreement with the expert {agreement:.2f}, {len(obs)} frames, "
                        f"train accuracy {acc:.3f}")
        finally:
            env.close()
    pd.DataFrame(dagger).to_csv(ctx.out / "dagger.csv", index=False)
    bc_eval, _ = _evaluate(net, cfg, cfg.reference_mode == "greedy", HELD_OUT_SEED + 500_000 + cfg.seed * 10_000)
    curve = []
    if cfg.total_timesteps:  # the cloned net refined by the shared trainer, its envs in this process
        model = PPO((None, [net]), lambda i: gym.make(cfg.env_id), horizon=1, config=cfg.ppo_config())
        try:
            curve = model.learn(cfg.total_timesteps).curve
        finally:
            model.close()
    pd.DataFrame(curve).to_csv(ctx.out / "curve.csv", index=False)
    meta = {"kind": "monolithic", "k": 1, "horizon": 1, "architecture": cfg.architecture,
            "obs_shape": list(obs.shape[1:]), "n_actions": n_actions, "env_id": cfg.env_id, "t_max": None,
            "reference_mode": cfg.reference_mode}
    save_student(ctx.out, None, [net], meta)
    metrics = {"env_id": cfg.env_id, "t_max": None, "reference_mode": cfg.reference_mode,
               "demo_frames": demo_frames, "demo_success": demo_success, "bc_accuracy": bc_accuracy,
               "dagger_iterations": cfg.dagger_iterations, "dagger_episodes": cfg.dagger_episodes,
               "dagger_beta": cfg.dagger_beta, "dagger_mode": cfg.dagger_mode,
               "dagger": dagger, "labelled_frames": int(len(obs)),
               "bc_success_reference": bc_eval["success"], "ppo_timesteps": cfg.total_timesteps,
               "total_timesteps": int(len(obs)) + cfg.total_timesteps, "eval_episodes": cfg.eval_episodes}
    evaluation = {}
    for mode in ("greedy", "sampled"):
        res, rows = _evaluate(net, cfg, mode == "greedy", EVALUATION_SEED + cfg.seed * 10_000)
        evaluation[mode] = rows
        metrics.update({f"success_{mode}": res["success"], f"return_{mode}": res["return"],
                        f"length_{mode}": res["length"]})
    metrics["success_reference"] = metrics[f"success_{cfg.reference_mode}"]
    save_json(ctx.out / "evaluation.json", evaluation)
    return metrics


def _evaluate(net: PolicyNet, cfg: BrowserTeacherConfig, greedy: bool, seed: int) -> tuple[dict, list]:
    env = gym.make(cfg.env_id)
    try:
        rows, _ = policy_episodes(net, env, cfg.eval_episodes, greedy, seed)
    finally:
        env.close()
    table = pd.DataFrame(rows)
    return ({"success": float(table.success.mean()), "return": float(table["return"].mean()),
             "length": float(table.length.mean())}, rows)


@stage("browser_rollouts", config=BrowserRolloutsConfig, inputs=("teacher",), version="1", headline="frames")
def browser_rollouts(ctx: StageContext) -> dict:
    """Roll the frozen BrowserEnv teacher out; store D with each state's labels read from ``info``."""
    cfg: BrowserRolloutsConfig = ctx.config
    torch.set_num_threads(1)
    _, (net,), meta = load_student(ctx.inputs["teacher"])
    net.eval()
    mode = cfg.mode or meta["reference_mode"]
    env = LabelledStates(gym.make(meta["env_id"]))
    episodes, steps, labels, typed = [], [], [], []
    try:
        i = 0
        while len(steps) < cfg.frames:
            rows, recorded = policy_episodes(net, env, 1, mode == "greedy", HELD_OUT_SEED + cfg.seed * 10_000 + i,
                                             record=True)
            labels += env.states[:-1]
            typed += [a.startswith("type:") for a in env.actions]
            episodes += rows
            steps += recorded
            i += 1
    finally:
        env.close()
    ep = pd.DataFrame(episodes)
    lengths = ep.length.to_numpy()
    step_index = np.array([s["step"] for s in steps], np.int32)
    arrays = {
        "obs": np.stack([s["obs"] for s in steps]), "actions": np.array([s["action"] for s in steps], np.int64),
        "rewards": np.array([s["reward"] for s in steps], np.float32), "episode_starts": step_index == 0,
        "step_index": step_index, "episode_index": np.repeat(np.arange(len(lengths), dtype=np.int32), lengths),
        "probs": np.stack([s["probs"] for s in steps]), "hidden": np.stack([s["hidden"] for s in steps]),
        "episode_success": ep.success.to_numpy(), "episode_return": ep["return"].to_numpy(np.float32),
        "episode_length": lengths, "episode_seed": ep.seed.to_numpy(),
        "text_focus": np.array([s["text_focus"] for s in labels], bool),
        "over_submit": np.array([s["over_submit"] for s in labels], bool),
        "page": np.array([s["page"] for s in labels], np.int8),
        "cursor_over": np.array([CURSOR_OVER.index(s["cursor_over"]) for s in labels], np.int8),
        "focus": np.array([FOCUS.index(s["focus"]) for s in labels], np.int8),
        "typed": np.array(typed, bool),
    }
    save_npz(ctx.out / "rollouts.npz", **arrays)
    ep.to_csv(ctx.out / "episodes.csv", index=False)
    names = env.unwrapped.codec.names()
    return {"frames": int(len(steps)), "episodes": int(len(ep)), "success_rate": float(ep.success.mean()),
            "return_mean": float(ep["return"].mean()), "mode": mode, "env_id": meta["env_id"], "action_names": names}


@summary("browser_teacher")
def describe_teacher(run: Run) -> str:
    m = run.metrics
    return (f"teacher on {m['env_id']}: {m['demo_frames']} cloned frames (expert success {m['demo_success']:.0%}, "
            f"BC accuracy {m['bc_accuracy']:.2f}), {m.get('dagger_iterations', 0)} DAgger iterations, "
            f"{m['ppo_timesteps']} PPO steps; success greedy "
            f"{m['success_greedy']:.1%}, sampled {m['success_sampled']:.1%} over {m['eval_episodes']} episodes")


@report_section("browser_teacher")
def report_teacher(ctx: ReportContext) -> list[str]:
    """The BrowserEnv teacher: cloning, PPO and its evaluation."""
    md = []
    for name in ctx.nodes("browser_teacher"):
        run = ctx.runs[name]
        m = run.metrics
        md += [f"## Teacher `{name}` on {m['env_id']}", "",
               "Behaviour cloning of the form expert (privileged: it reads field values, the focus and element "
               "positions from the page, and acts with the ordinary actions from any state) into the chapter's pixel "
               "CNN, DAgger on the learner's own states, then PPO (the shared trainer as a one-unit graph).", "",
               "| demo frames | expert success (%) | BC train accuracy | after BC + DAgger, success (%) | PPO steps | "
               "greedy success (%) | sampled success (%) | sampled return | episodes | key |",
               "|---|---|---|---|---|---|---|---|---|---|",
               f"| {m['demo_frames']} | {100 * m['demo_success']:.1f} | {m['bc_accuracy']:.3f} | "
               f"{100 * m['bc_success_reference']:.1f} ({m['reference_mode']}) | {m['ppo_timesteps']} | "
               f"{100 * m['success_greedy']:.1f} | {100 * m['success_sampled']:.1f} | {m['return_sampled']:.3f} | "
               f"{m['eval_episodes']} | `{short_key(run)}` |", ""]
        if m.get("dagger"):
            md += [f"DAgger ({m['dagger_iterations']} iterations of {m['dagger_episodes']} episodes, the learner's "
                   f"actions {m.get('dagger_mode', m['reference_mode'])}; in iteration i the expert's action is taken "
                   "with probability beta = dagger_beta^i, else the learner's; the form expert labels every visited "
                   "state; cloning goes on over the aggregated frames). Success is that of the collecting mixture, "
                   "agreement that of the learner's own choice with the expert's label, both before the iteration's "
                   "update.", "", "| iteration | beta | success while collecting (%) | learner = expert (% of steps) | "
                   "new frames | frames | train accuracy |", "|---|---|---|---|---|---|---|"]
            md += [f"| {d['iteration']} | {d.get('beta', 0.0):.3f} | {100 * d['learner_success']:.1f} | "
                   f"{100 * d['expert_agreement']:.1f} | {d['new_frames']} | {d['frames']} | {d['train_accuracy']:.3f} |"
                   for d in m["dagger"]]
            md += [""]
        ctx.data.setdefault("browser_teacher", {})[name] = m
    return md


__all__ = ["browser_teacher", "browser_rollouts", "behaviour_clone", "policy_episodes"]
