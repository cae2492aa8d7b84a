"""The `distill` and `monolithic` stages: students from the teacher's rollouts and the regimes.

Each writes a student artifact (:mod:`synth.nets.student` reads and writes it).
"""

from __future__ import annotations


import numpy as np
import torch

from synth.artifacts import load_json, load_npz, save_json
from synth.distill.config import DistillConfig, MonolithicConfig
from synth.nets.student import save_student
from synth.distill.core import distill_policy, mean_kl, router_accuracy, train_router
from synth.nets.policy import PolicyNet, RouterNet, frozen_count, matched_width, param_count, router_size
from synth.errors import ArtifactError
from synth.pipeline.registry import StageContext, stage, summary
from synth.pipeline.store import Run

def _split(d: dict[str, np.ndarray], share: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Frame masks (train, validation) splitting whole episodes."""
    episodes = d["episode_index"]
    n_ep = int(episodes.max()) + 1
    held = np.random.default_rng(seed).random(n_ep) < share if share > 0 else np.zeros(n_ep, bool)
    if held.all():
        held[0] = False
    val = held[episodes]
    return ~val, val


def _teacher_meta(ctx: StageContext, d: dict[str, np.ndarray]) -> dict:
    teacher = ctx.inputs["teacher"]
    return {"architecture": teacher.manifest["config"]["architecture"], "obs_shape": list(d["obs"].shape[1:]),
            "n_actions": int(d["probs"].shape[1]), "env_id": teacher.metrics["env_id"],
            "t_max": teacher.metrics["t_max"], "reference_mode": teacher.metrics["reference_mode"]}


def _teacher_encoder(ctx: StageContext) -> torch.nn.Module:
    """The teacher's features extractor, for a router on the shared encoder."""
    from synth.teacher.loading import TEACHER_FILE, load_policy

    return load_policy(ctx.inputs["teacher"].file(TEACHER_FILE)).policy.features_extractor


@stage("distill", config=DistillConfig, inputs=("teacher", "rollouts", "regimes"), version="1",
       headline="router_accuracy")
def distill(ctx: StageContext) -> dict:
    """One specialist per regime (KL to the teacher, same steps each) and a router on the smoothed labels."""
    cfg: DistillConfig = ctx.config
    torch.set_num_threads(1)
    d = load_npz(ctx.inputs["rollouts"].file("rollouts.npz"))
    labels = load_npz(ctx.inputs["regimes"].file("labels.npz"))["labels"]
    if len(labels) != len(d["obs"]):
        raise ArtifactError(f"{ctx.node}: regimes has {len(labels)} labels for {len(d['obs'])} frames; "
                            "both must come from the same rollouts")
    k = int(ctx.inputs["regimes"].metrics["k"])
    meta = _teacher_meta(ctx, d)
    train, val = _split(d, cfg.validation_share, cfg.seed)
    obs, probs = d["obs"], d["probs"]
    specialists, kl = [], []
    bar = ctx.progress(total=k * cfg.specialist_steps + cfg.router_steps, desc="distill", unit="step")
    for r in range(k):
        torch.manual_seed(cfg.seed * 100 + r)
        net = PolicyNet(meta["architecture"], tuple(meta["obs_shape"]), meta["n_actions"])
        m_tr, m_val = train & (labels == r), val & (labels == r)
        before = mean_kl(net, obs[m_val], probs[m_val])
        distill_policy(net, obs[m_tr], probs[m_tr], cfg.specialist_steps, cfg.batch_size, cfg.learning_rate,
                       seed=cfg.seed * 100 + r, progress=bar)
        kl.append({"regime": r, "train_frames": int(m_tr.sum()), "val_frames": int(m_val.sum()),
                   "kl_before": before, "kl_after": mean_kl(net, obs[m_val], probs[m_val]),
                   "kl_after_train": mean_kl(net, obs[m_tr], probs[m_tr])})
        specialists.append(net)
    torch.manual_seed(cfg.seed)
    router = RouterNet(meta["architecture"], tuple(meta["obs_shape"]), k, cfg.router_hidden,
                       shared_encoder=cfg.router_encoder == "shared")
    if router.shared_encoder:
        router.share_encoder(_teacher_encoder(ctx))
    train_router(router, obs[train], labels[train], k, cfg.router_steps, cfg.batch_size, cfg.learning_rate,
                 seed=cfg.seed, progress=bar)
    bar.close()
    pool = sum(param_count(s) for s in specialists)
    counts = {"pool_params": pool, "router_params": param_count(router), "router_frozen_params": frozen_count(router),
              "student_params": pool + param_count(router) + frozen_count(router)}
    meta.update(kind="graph", k=k, horizon=cfg.horizon, width=1.0, router_hidden=cfg.router_hidden,
                router_encoder=cfg.router_encoder, **counts)
    save_student(ctx.out, router, specialists, meta)
    save_json(ctx.out / "distill.json", {"specialists": kl})
    return {"k": k, "horizon": cfg.horizon, **counts, "router_encoder": cfg.router_encoder,
            "router_accuracy": router_accuracy(router, obs[val], labels[val]) if val.any() else None,
            "router_accuracy_train": router_accuracy(router, obs[train], labels[train]),
            "val_kl_mean": float(np.mean([r["kl_after"] for r in kl]))}


@stage("monolithic", config=MonolithicConfig, inputs=("teacher", "rollouts", "regimes?"), version="1",
       headline="val_kl")
def monolithic(ctx: StageContext) -> dict:
    """A single student with the pool's parameter count, distilled from the teacher on all of D."""
    cfg: MonolithicConfig = ctx.config
    torch.set_num_threads(1)
    d = load_npz(ctx.inputs["rollouts"].file("rollouts.npz"))
    meta = _teacher_meta(ctx, d)
    if cfg.k is not None:
        k = cfg.k
    elif "regimes" in ctx.inputs:
        k = int(ctx.inputs["regimes"].metrics["k"])
    else:
        raise ArtifactError(f"{ctx.node}: set `k` or give a `regimes` input to match the pool's parameters")
    shape, n_actions, arch = tuple(meta["obs_shape"]), meta["n_actions"], meta["architecture"]
    pool = k * param_count(PolicyNet(arch, shape, n_actions))
    router = router_size(arch, shape, k, cfg.router_hidden, cfg.router_encoder) if cfg.match == "pool_router" else 0
    target = pool + router
    width = matched_width(arch, shape, n_actions, target)
    torch.manual_seed(cfg.seed)
    net = PolicyNet(arch, shape, n_actions, width)
    train, val = _split(d, cfg.validation_share, cfg.seed)
    bar = ctx.progress(total=cfg.steps, desc="monolithic", unit="step")
    distill_policy(net, d["obs"][train], d["probs"][train], cfg.steps, cfg.batch_size, cfg.learning_rate,
                   seed=cfg.seed, progress=bar)
    bar.close()
    params = param_count(net)
    counts = {"params": params, "student_params": params, "pool_params": pool, "match": cfg.match,
              "matched_params": target, "router_params_matched": router}
    meta.update(kind="monolithic", k=1, horizon=10, width=width, **counts)
    save_student(ctx.out, None, [net], meta)
    return {**counts, "param_ratio": params / target, "width": width,
            "val_kl": mean_kl(net, d["obs"][val], d["probs"][val]) if val.any() else None}


@summary("distill")
def describe_distill(run: Run) -> str:
    rows = load_json(run.file("distill.json"))["specialists"]
    m = run.metrics
    lines = [f"K={m['k']} specialists, H={m['horizon']}, pool {m['pool_params']} parameters + router "
             f"{m['router_params']} trainable + {m.get('router_frozen_params', 0)} frozen "
             f"({m.get('router_encoder', 'own')} encoder); router accuracy on held-out episodes {m['router_accuracy']}"]
    for r in rows:
        lines.append(f"  s{r['regime']}: {r['train_frames']} frames, held-out KL {r['kl_before']:.3f} -> {r['kl_after']:.3f}")
    return "\n".join(lines)


@summary("monolithic")
def describe_monolithic(run: Run) -> str:
    m = run.metrics
    return (f"monolithic student: {m['params']} parameters (pool: {m['pool_params']}, matched to "
            f"{m.get('match', 'pool')} = {m.get('matched_params', m['pool_params'])}, ratio {m['param_ratio']:.3f}, "
            f"width x{m['width']:.2f}); held-out KL {m['val_kl']}")
