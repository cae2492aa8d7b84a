"""The maths of the shared graph trainer, as pure functions on arrays and tensors.

A policy graph is trained with PPO at two levels (Section 5.3's training template):

* each **unit** on its own steps. Its advantage is GAE over its *segment*: the contiguous
  steps it acted. A segment ends where the unit stops acting (it returned and another unit was
  called, the episode ended, or the rollout ended); there the TD target bootstraps from that
  unit's own value of the state it left in (:func:`segment_gae`), never from the value head of
  whichever unit acts next. Termination bootstraps nothing; truncation (T_max) bootstraps, as
  SB3 does since its ``TimeLimit.truncated`` fix.
* the **router** on call-level macro-transitions ``(s_call, i, R, d, s_return, dt)``, with
  ``R`` the reward discounted within the call and ``gamma**dt`` between calls
  (:func:`call_gae`).

Then the loss terms: PPO's clipped surrogate with its diagnostics (:func:`ppo_terms`), the
Switch-style load-balancing loss on the router (:func:`balance_loss`), the imitation KL to
the teacher (:func:`imitation_kl`) and, with learned returns, the termination advantage of a
chosen return (:func:`termination_advantage`). Each is checked by hand in ``tests/ppo/test_ppo_core.py``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F


def segment_ends(units: np.ndarray, dones: np.ndarray) -> np.ndarray:
    """Where each acting unit's segment ends, for ``(T, E)`` arrays of acting unit and episode end.

    A step ends a segment when the episode ends there, the next step is acted by another unit,
    or it is the rollout's last step.

    >>> segment_ends(np.array([[0], [0], [1], [1]]), np.zeros((4, 1), bool))[:, 0].tolist()
    [False, True, False, True]
    """
    ends = np.ones_like(dones, dtype=bool)
    ends[:-1] = dones[:-1].astype(bool) | (units[1:] != units[:-1])
    return ends


def segment_gae(rewards: np.ndarray, values: np.ndarray, next_values: np.ndarray,
                terminated: np.ndarray, ends: np.ndarray, gamma: float,
                lam: float) -> tuple[np.ndarray, np.ndarray]:
    """Unit-local GAE over ``(T, E)`` step arrays (or ``(T,)`` for one env).

    Args:
        rewards: Reward of each step.
        values: The acting unit's value of the state it acted in.
        next_values: The acting unit's value of the state after the step; read only where a
            segment ends and the episode did not terminate.
        terminated: The episode terminated at this step (no bootstrap).
        ends: The step ends its unit's segment (see :func:`segment_ends`); inside a segment the
            target bootstraps from ``values[t + 1]``, the same unit's value.
        gamma: Discount.
        lam: GAE lambda.

    Returns:
        ``(advantages, returns)``, with ``returns = advantages + values`` (SB3's convention).
    """
    adv = np.zeros_like(rewards, dtype=np.float32)
    running = np.zeros(rewards.shape[1:], np.float32)
    for t in reversed(range(len(rewards))):
        inside = ~ends[t]
        following = values[t + 1] if t + 1 < len(rewards) else next_values[t]
        bootstrap = np.where(inside, following, next_values[t] * (1.0 - terminated[t]))
        delta = rewards[t] + gamma * bootstrap - values[t]
        running = delta + gamma * lam * inside * running
        adv[t] = running
    return adv, adv + values


def call_gae(rewards: np.ndarray, values: np.ndarray, next_values: np.ndarray, dts: np.ndarray,
             terminated: np.ndarray, ends: np.ndarray, gamma: float,
             lam: float) -> tuple[np.ndarray, np.ndarray]:
    """Call-level GAE over one env's completed calls, in order.

    ``delta_j = R_j + gamma**dt_j * V(s_return_j) * (1 - terminated_j) - V(s_call_j)`` and
    ``A_j = delta_j + gamma**dt_j * lam * A_{j+1}`` within a chain of consecutive calls.

    Args:
        rewards: ``R_j``, the reward discounted within the call (``sum_i gamma^i r_i``).
        values: ``V(s_call_j)`` under the router.
        next_values: ``V(s_return_j)`` under the router (bootstrap unless terminated).
        dts: Environment steps the call lasted.
        terminated: The episode terminated inside the call (truncation still bootstraps).
        ends: The chain ends after call ``j`` (last call of its episode, or the last
            completed call of the rollout).
        gamma: Discount per environment step.
        lam: GAE lambda per call.

    Returns:
        ``(advantages, returns)``.
    """
    adv = np.zeros(len(rewards), np.float32)
    running = 0.0
    for j in reversed(range(len(rewards))):
        discount = gamma ** float(dts[j])
        if ends[j]:
            running = 0.0
        delta = rewards[j] + discount * next_values[j] * (1.0 - float(terminated[j])) - values[j]
        running = delta + discount * lam * running
        adv[j] = running
    return adv, adv + np.asarray(values, np.float32)


def normalise(adv: torch.Tensor) -> torch.Tensor:
    """Advantages scaled to zero mean and unit std (left as they are for a single sample)."""
    if len(adv) < 2:
        return adv
    return (adv - adv.mean()) / (adv.std() + 1e-8)


@dataclass
class PPOTerms:
    """The PPO loss of one module on one minibatch, with CleanRL's diagnostics."""

    loss: torch.Tensor
    policy_loss: float
    value_loss: float
    entropy: float
    approx_kl: float
    clip_fraction: float
    logp_all: torch.Tensor


def ppo_terms(logits: torch.Tensor, values: torch.Tensor, actions: torch.Tensor, old_logp: torch.Tensor,
              adv: torch.Tensor, returns: torch.Tensor, clip_range: float, vf_coef: float,
              ent_coef: float) -> PPOTerms:
    """Clipped surrogate + value loss - entropy bonus, and ``approx_kl`` (Schulman's k3
    estimator ``(r - 1) - log r``) and the share of clipped ratios.

    ``adv`` is used as given (normalise before).
    """
    logp_all = F.log_softmax(logits, dim=-1)
    logp = logp_all.gather(1, actions[:, None]).squeeze(1)
    log_ratio = logp - old_logp
    ratio = log_ratio.exp()
    policy = -torch.min(ratio * adv, ratio.clamp(1 - clip_range, 1 + clip_range) * adv).mean()
    value = F.mse_loss(values, returns)  # SB3's unclipped value loss
    entropy = -(logp_all.exp() * logp_all).sum(-1).mean()
    with torch.no_grad():
        approx_kl = ((ratio - 1) - log_ratio).mean().item()
        clipped = ((ratio - 1).abs() > clip_range).float().mean().item()
    return PPOTerms(loss=policy + vf_coef * value - ent_coef * entropy, policy_loss=policy.item(),
                    value_loss=value.item(), entropy=entropy.item(), approx_kl=approx_kl,
                    clip_fraction=clipped, logp_all=logp_all)


@dataclass
class StackedTerms:
    """:func:`ppo_terms` of K modules at once, one per row of ``(K, N)`` inputs: ``loss`` the sum of the K
    modules' losses (each one's gradient reaches its own parameters only), the diagnostics per module."""

    loss: torch.Tensor
    losses: list[float]
    policy_loss: list[float]
    value_loss: list[float]
    entropy: list[float]
    approx_kl: list[float]
    clip_fraction: list[float]


def stacked_ppo_terms(logits: torch.Tensor, values: torch.Tensor, actions: torch.Tensor, old_logp: torch.Tensor,
                      adv: torch.Tensor, returns: torch.Tensor, rows: torch.Tensor, clip_range: float, vf_coef: float,
                      ent_coef: float) -> StackedTerms:
    """:func:`ppo_terms` of module ``k`` on its first ``rows[k]`` rows of ``(K, N, ...)`` inputs (the rest
    padding), its advantages normalised over those rows as :func:`normalise` does (left as they are for a
    single row); every mean is over a module's own rows. Module ``k``'s terms equal ``ppo_terms`` on its
    rows alone, up to float summation order."""
    mask = (torch.arange(logits.shape[1])[None] < rows[:, None]).float()
    n = rows.float()
    mean = lambda x: (x * mask).sum(1) / n  # noqa: E731
    centre = mean(adv)
    # sqrt(sum of squares / (n - 1)) as a ratio of two norms: the norm kernel's scalar square root is exact,
    # torch.sqrt (MKL's VML) rounds otherwise on AMD than on Intel CPUs (synth/numerics.py); mask[:, 1:]
    # holds n - 1 ones, so its norm is sqrt(n - 1)
    spread = torch.linalg.vector_norm((adv - centre[:, None]) * mask, dim=1)
    std = spread / torch.linalg.vector_norm(mask[:, 1:], dim=1).clamp_min(1.0)
    norm = torch.where((n >= 2)[:, None], (adv - centre[:, None]) / (std[:, None] + 1e-8), adv)
    logp_all = F.log_softmax(logits, dim=-1)
    logp = logp_all.gather(2, actions[..., None]).squeeze(2)
    log_ratio = logp - old_logp
    ratio = log_ratio.exp()
    policy = -mean(torch.min(ratio * norm, ratio.clamp(1 - clip_range, 1 + clip_range) * norm))
    value = mean((values - returns) ** 2)
    entropy = mean(-(logp_all.exp() * logp_all).sum(-1))
    losses = policy + vf_coef * value - ent_coef * entropy
    with torch.no_grad():
        approx_kl = mean((ratio - 1) - log_ratio)
        clipped = mean(((ratio - 1).abs() > clip_range).float())
        table = torch.stack([losses, policy, value, entropy, approx_kl, clipped]).tolist()
    return StackedTerms(losses.sum(), *table)


@dataclass
class JointTerms(PPOTerms):
    """:class:`PPOTerms` of a unit with a return head, and the head's mean return probability."""

    return_prob: float = 0.0


def bernoulli_logp(logit: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(log sigmoid(x), log(1 - sigmoid(x)))``, stable for large ``|x|``.

    >>> [round(float(v), 4) for v in bernoulli_logp(np.array([0.0]))[0]]
    [-0.6931]
    """
    return -np.logaddexp(0.0, -logit), -np.logaddexp(0.0, logit)


def joint_ppo_terms(logits: torch.Tensor, values: torch.Tensor, return_logit: torch.Tensor, actions: torch.Tensor,
                    is_action: torch.Tensor, decided: torch.Tensor, old_logp: torch.Tensor, adv: torch.Tensor,
                    returns: torch.Tensor, clip_range: float, vf_coef: float, ent_coef: float) -> JointTerms:
    """PPO terms of a unit whose decision per row is (return now?, action): the log-prob of a row is
    the return head's (``log(1 - beta)`` where the unit went on, ``log beta`` on a return row, nothing
    where it did not decide: before k_min, or at k_max) plus the action's (acting rows only); the
    entropy likewise; the value loss is over acting rows only.

    Args:
        is_action: Bool per row: an acting step (else a return row, which has no action).
        decided: Bool per row: the head decided there (always on a return row).
    """
    logp_all = F.log_softmax(logits, dim=-1)
    act = is_action.float()
    dec = decided.float()
    logp_action = logp_all.gather(1, actions[:, None]).squeeze(1)
    logp_return = torch.where(is_action, F.logsigmoid(-return_logit), F.logsigmoid(return_logit))
    logp = act * logp_action + dec * logp_return
    log_ratio = logp - old_logp
    ratio = log_ratio.exp()
    policy = -torch.min(ratio * adv, ratio.clamp(1 - clip_range, 1 + clip_range) * adv).mean()
    n_act = act.sum().clamp_min(1.0)
    value = (act * (values - returns) ** 2).sum() / n_act
    beta = torch.sigmoid(return_logit)
    ent_action = -(logp_all.exp() * logp_all).sum(-1)
    ent_return = -(beta * F.logsigmoid(return_logit) + (1 - beta) * F.logsigmoid(-return_logit))
    entropy = (act * ent_action + dec * ent_return).mean()
    with torch.no_grad():
        approx_kl = ((ratio - 1) - log_ratio).mean().item()
        clipped = ((ratio - 1).abs() > clip_range).float().mean().item()
        prob = (beta * dec).sum().item() / max(dec.sum().item(), 1.0)
    return JointTerms(loss=policy + vf_coef * value - ent_coef * entropy, policy_loss=policy.item(),
                      value_loss=value.item(), entropy=entropy.item(), approx_kl=approx_kl,
                      clip_fraction=clipped, logp_all=logp_all, return_prob=prob)


def termination_advantage(v_router: np.ndarray, v_unit: np.ndarray, deliberation_cost: float = 0.0,
                          centre: float = 0.0) -> np.ndarray:
    """The advantage of a unit's chosen return in state ``s``: ``V_router(s) - V_unit(s) - centre - xi``.

    Option-critic's termination advantage ([OC] Theorem 2: return where the policy over options expects
    more from ``s`` than the option), less Harb et al.'s deliberation cost ``xi`` (``deliberation_cost``,
    a margin the router's value must clear) and ``centre``, the critics' systematic gap where it is
    taken off (the mean of ``V_router - V_unit`` over the rollout's decision states; 0 keeps the gap).

    >>> termination_advantage(np.array([2.0], np.float32), np.array([0.5], np.float32), 0.25).tolist()
    [1.25]
    """
    gap = np.asarray(v_router, np.float32) - np.asarray(v_unit, np.float32)
    return (gap - np.float32(centre + deliberation_cost)).astype(np.float32)


def step_switch_rate(units: np.ndarray, dones: np.ndarray) -> float:
    """Changes of the acting unit between consecutive steps per step, for ``(T, E)`` step arrays, never
    across an episode end (:func:`synth.graph.trace.switch_rate`'s count, on a rollout's arrays; a
    rollout's first step has no predecessor in it).

    >>> step_switch_rate(np.array([[0], [0], [1], [1]]), np.zeros((4, 1), bool))
    0.25
    """
    switched = (units[1:] != units[:-1]) & ~dones[:-1].astype(bool)
    return float(switched.sum() / units.size) if units.size else float("nan")


def balance_loss(choices: torch.Tensor, probs: torch.Tensor, k: int) -> torch.Tensor:
    """Switch Transformer's load-balancing loss ``K * sum_i f_i P_i``.

    ``f_i`` is the share of calls routed to unit ``i`` and ``P_i`` the mean routing probability
    of ``i``: 1 at uniform usage, ``K`` when every call goes to one unit with probability 1.

    >>> round(balance_loss(torch.tensor([0, 1]), torch.tensor([[.5, .5], [.5, .5]]), 2).item(), 6)
    1.0
    """
    f = torch.bincount(choices, minlength=k).float() / len(choices)
    return k * (f * probs.mean(0)).sum()


def imitation_kl(teacher_probs: torch.Tensor, logp_all: torch.Tensor) -> torch.Tensor:
    """Mean ``KL(pi_teacher || pi_unit)`` over a batch, from teacher probabilities and unit log-probs."""
    p = teacher_probs.clamp_min(1e-8)
    return (teacher_probs * (p.log() - logp_all)).sum(-1).mean()


def explained_variance(predicted: np.ndarray, target: np.ndarray) -> float:
    """``1 - Var[target - predicted] / Var[target]`` (nan when the target is constant), as SB3 has it."""
    var = np.var(target)
    return float("nan") if var == 0 else float(1 - np.var(target - predicted) / var)


def usage_shares(choices: np.ndarray, k: int) -> np.ndarray:
    """Share of ``choices`` that went to each of ``k`` units (zeros when there are none)."""
    counts = np.bincount(np.asarray(choices, np.int64), minlength=k).astype(np.float64)
    return counts / counts.sum() if counts.sum() else counts


def sample_categorical(logits: np.ndarray, rng: np.random.Generator | None = None,
                       u: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """One sample per row of ``(N, A)`` logits by inverse CDF, and its log-probability; the
    uniforms are ``u`` (one per row) if given, else drawn from ``rng``.

    >>> a, lp = sample_categorical(np.array([[0.0, -np.inf]]), np.random.default_rng(0))
    >>> a.tolist(), lp.tolist()
    ([0], [0.0])
    """
    z = logits - logits.max(axis=1, keepdims=True)
    logp = z - np.log(np.exp(z).sum(axis=1, keepdims=True))
    cdf = np.cumsum(np.exp(logp), axis=1)
    u = (rng.random(len(logits)) if u is None else np.asarray(u))[:, None] * cdf[:, -1:]
    choice = np.minimum((u >= cdf).sum(axis=1), logits.shape[1] - 1)
    return choice, logp[np.arange(len(logits)), choice]
