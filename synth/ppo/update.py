"""The learning half of :class:`~synth.ppo.trainer.GraphPPO`: after each rollout, the targets (unit-local
GAE, call-level GAE), PPO epochs on each unit's own steps and on the router's completed calls, and their
diagnostics. The maths is in :mod:`synth.ppo.core`; the module docstring of :mod:`synth.ppo.trainer`
says what each level is trained on.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import torch
from torch import nn
from torch.optim.adam import adam

from synth.nets.policy import stacked_own_rows, stacked_own_rows_and_router
from synth.ppo.core import (
    balance_loss, call_gae, explained_variance, imitation_kl, joint_ppo_terms, normalise, ppo_terms, segment_ends,
    segment_gae, stacked_ppo_terms, step_switch_rate, termination_advantage, usage_shares,
)

if TYPE_CHECKING:
    from synth.ppo.trainer import Call


class GraphUpdates:
    """PPO updates of a router and its units, mixed into :class:`~synth.ppo.trainer.GraphPPO` (it reads
    the trainer's nets, return heads, optimizers, config, teacher and state)."""

    @torch.no_grad()
    def _unit_targets(self, buf) -> tuple[np.ndarray, np.ndarray]:
        """Unit-local advantages and returns; bootstrap values of segment ends forwarded here, by
        the units as they were during collection (they have not been updated since). With
        ``unit_bootstrap: router`` (``buf["call_end"]``: the steps after which a call returned, chosen or
        forced, the episode going on) a call's end also ends its unit's segment, where the router re-called
        the same unit too, and bootstraps from the router's value of the return state, the router as it
        was during collection; a call that returns at the next rollout's first step is not marked (its
        last step ends this rollout's segment, bootstrapped from the unit's own value)."""
        ends = segment_ends(buf["units"], buf["dones"])
        call_end = buf.get("call_end")
        from_router = np.zeros_like(ends) if call_end is None else call_end & ~buf["dones"]
        ends = ends | from_router
        need = ends & ~buf["terminated"] & ~from_router
        next_values = np.zeros_like(buf["values"])
        for k in range(self.k):
            rows = need & (buf["units"] == k)
            if rows.any():
                next_values[rows] = self.specialists[k].logits_and_value(
                    self._minibatch(buf["next_obs"][rows], self._conv_units))[1].numpy()
        if from_router.any():
            next_values[from_router] = self._router_values(buf["next_obs"][from_router])
        return segment_gae(buf["rewards"], buf["values"], next_values, buf["terminated"].astype(np.float32),
                           ends, self.cfg.gamma, self.cfg.gae_lambda)

    @torch.no_grad()
    def _router_targets(self, calls: list[Call]) -> dict[str, np.ndarray]:
        """Log-probs, values, advantages and returns of the completed calls under the current router."""
        logits, values = self.router.logits_and_value(self._minibatch(np.stack([c.obs for c in calls]), self._conv_router))
        next_values = self.router.logits_and_value(
            self._minibatch(np.stack([c.s_return for c in calls]), self._conv_router))[1].numpy()
        choices = np.array([c.choice for c in calls])
        logp = torch.log_softmax(logits, -1).numpy()[np.arange(len(calls)), choices]
        values = values.numpy()
        adv = np.zeros(len(calls), np.float32)
        for env in {c.env for c in calls}:
            idx = [j for j, c in enumerate(calls) if c.env == env]
            ends = np.array([calls[j].episode_end for j in idx])
            ends[-1] = True
            adv[idx] = call_gae(np.array([calls[j].reward for j in idx]), values[idx], next_values[idx],
                                np.array([calls[j].dt for j in idx]), np.array([calls[j].terminated for j in idx]),
                                ends, self.cfg.gamma, self.cfg.gae_lambda)[0]
        return {"obs": np.stack([c.obs for c in calls]), "choices": choices, "logp": logp.astype(np.float32),
                "values": values, "adv": adv, "returns": adv + values}

    def _router_values(self, obs: np.ndarray, chunk: int | None = None) -> np.ndarray:
        """The router's value of each observation (forwarded in ``chunk`` rows at a time; None: at once)."""
        chunk = chunk or max(len(obs), 1)
        return np.concatenate([self.router.logits_and_value(self._minibatch(obs[i:i + chunk], self._conv_router))[1].numpy()
                               for i in range(0, len(obs), chunk)] or [np.zeros(0, np.float32)])

    def _teacher(self, obs: np.ndarray) -> np.ndarray | None:
        if self.teacher_probs is None:
            return None
        return np.concatenate([self.teacher_probs(obs[i:i + 4096]) for i in range(0, len(obs), 4096)])

    def _anneal(self) -> None:
        if self.cfg.anneal_lr:
            frac = 1.0 - self.state.update / self.cfg.updates
            for opt in self.optimizers:
                for group in opt.param_groups:
                    group["lr"] = frac * self.cfg.learning_rate

    def update(self, buf) -> dict[str, float]:
        """PPO epochs over the rollout; returns losses and per-module diagnostics."""
        self._anneal()
        adv, returns = self._unit_targets(buf)
        flat = lambda a: a.reshape(-1, *a.shape[2:])  # noqa: E731
        steps = {"obs": flat(buf["obs"]), "actions": flat(buf["actions"]), "logp": flat(buf["logp"]),
                 "units": flat(buf["units"]), "adv": flat(adv), "returns": flat(returns),
                 "values": flat(buf["values"]), "teacher": self._teacher(flat(buf["obs"]))}
        stats = _Stats()
        for k in range(self.k):
            mask = steps["units"] == k
            stats.set(f"unit{k}/usage", float(mask.mean()))
            stats.set(f"unit{k}/explained_variance",
                      explained_variance(steps["values"][mask], steps["returns"][mask]) if mask.any() else float("nan"))
        calls = buf["calls"] if self.router is not None else []
        self._return_stats(calls, stats)
        self.state.forced_returns += int(stats.fixed["returns/forced"])
        self.state.chosen_returns += int(stats.fixed["returns/chosen"])
        if self.learned_returns:
            steps["decided"] = flat(buf["decided"])
            go_on = (steps["obs"][steps["decided"]], steps["values"][steps["decided"]])
            steps["return_rows"] = self._return_targets(buf["return_rows"], stats, go_on)
            stats.set("returns/decided_pct", 100.0 * float(steps["decided"].mean()))
            self._learned_return_stats(buf, stats)
        route = self._router_targets(calls) if calls else None
        if route is not None:
            stats.set("router/explained_variance", explained_variance(route["values"], route["returns"]))
            for k, share in enumerate(usage_shares(route["choices"], self.k)):
                stats.set(f"router/usage{k}", float(share))
        stopped: set[str] = set()
        stacked = self.stacked_units and not self.learned_returns and steps["teacher"] is None
        for _ in range(self.cfg.n_epochs):
            epoch = _Stats()
            router_on = route is not None and "router" not in stopped
            if stacked:  # with the router's minibatches folded in where it stacks with the units
                self._stacked_unit_epoch(steps, epoch, stopped, route if router_on and self.stacked_router else None)
            else:
                self._unit_epoch(steps, epoch, stopped)
            if router_on and not (stacked and self.stacked_router):
                self._router_epoch(route, epoch)
            stats.absorb(epoch)
            if self.cfg.target_kl is not None:
                stopped |= {name for name in ["router", *(f"unit{k}" for k in range(self.k))]
                            if epoch.mean(f"{name}/approx_kl") > self.cfg.target_kl}
        return stats.summary()

    @staticmethod
    def _return_stats(calls: list[Call], stats: _Stats) -> None:
        """Forced vs chosen returns among the calls completed in the rollout (those the episode's end
        cut are neither), and the calls' mean duration."""
        forced = sum(c.ended == "forced" for c in calls)
        chosen = sum(c.ended == "returned" for c in calls)
        stats.set("returns/forced", float(forced))
        stats.set("returns/chosen", float(chosen))
        stats.set("returns/forced_pct", 100.0 * forced / (forced + chosen) if forced + chosen else float("nan"))
        stats.set("returns/mean_call_steps", float(np.mean([c.dt for c in calls])) if calls else float("nan"))

    @staticmethod
    def _learned_return_stats(buf: dict, stats: _Stats) -> None:
        """Learned returns' rollout diagnostics: the heads' mean return probability over the decision
        states, chosen returns as a share of the finished calls, and the switch rate per step (the acting
        unit changing between consecutive steps of an episode: at most 1/k_min with learned returns,
        1/H under fixed commitment)."""
        forced, chosen = stats.fixed["returns/forced"], stats.fixed["returns/chosen"]
        stats.set("returns/return_prob", buf["return_prob"])
        stats.set("returns/chosen_pct", 100.0 * chosen / (forced + chosen) if forced + chosen else float("nan"))
        stats.set("returns/switch_rate", step_switch_rate(buf["units"], buf["dones"]))

    @torch.no_grad()
    def _return_targets(self, rows: list[dict], stats: _Stats | None = None,
                        go_on: tuple[np.ndarray, np.ndarray] | None = None) -> dict[str, np.ndarray]:
        """The return rows of the rollout: a unit's choice to return in state ``s``, with the advantage
        :func:`~synth.ppo.core.termination_advantage` ``V_router(s) - V_unit(s) - centre - xi``
        (option-critic's: return where the router expects more from ``s`` than the unit itself, by more
        than the ``deliberation_cost`` xi), the router as it stands before the update. ``go_on``: the
        observations and unit values of the rollout's states where a head decided to go on; with them the
        gap is measured there too (``stats``: ``returns/value_gap`` at the return states,
        ``returns/value_gap_go_on`` at these) and, with ``centre_return_gap``, ``centre`` is the mean gap
        over all decision states (returns and go-ons), else 0."""
        cfg = self.cfg
        obs = np.stack([r["obs"] for r in rows]) if rows else None
        v_router = self._router_values(obs) if rows else np.zeros(0, np.float32)
        v_unit = np.array([r["value"] for r in rows], np.float32)
        gap = v_router - v_unit
        go_gap = (self._router_values(go_on[0], 512) - go_on[1] if go_on is not None and len(go_on[0])
                  else np.zeros(0, np.float32))
        decisions = np.concatenate([gap, go_gap])
        centre = float(decisions.mean()) if cfg.centre_return_gap and len(decisions) else 0.0
        adv = termination_advantage(v_router, v_unit, cfg.deliberation_cost, centre)
        if stats is not None:
            mean = lambda a: float(a.mean()) if len(a) else float("nan")  # noqa: E731
            stats.set("returns/value_gap", mean(gap))
            stats.set("returns/value_gap_go_on", mean(go_gap))
            stats.set("returns/termination_adv", mean(adv))
        if not rows:
            return {"unit": np.zeros(0, np.int64)}
        return {"unit": np.array([r["unit"] for r in rows]), "obs": obs, "logp": np.array([r["logp"] for r in rows], np.float32),
                "adv": adv}

    def _unit_epoch(self, steps: dict, stats: _Stats, stopped: set[str]) -> None:
        """One PPO epoch of every unit over its own buffer, in minibatches: the steps it acted and,
        with learned returns, its return rows (``log beta``, no action, no value target). With
        learned returns an acting step's log-prob is the action's plus ``log(1 - beta)`` where the
        unit's head decided to go on, and the entropy the action's plus the head's Bernoulli entropy
        where it decided (:func:`~synth.ppo.core.joint_ppo_terms`); without, plain
        :func:`~synth.ppo.core.ppo_terms`."""
        cfg = self.cfg
        learned = self.learned_returns
        ret = steps["return_rows"] if learned else None
        for k, net in enumerate(self.specialists):
            act_rows = np.flatnonzero(steps["units"] == k)
            ret_rows = np.flatnonzero(ret["unit"] == k) if learned else act_rows[:0]
            if len(act_rows) + len(ret_rows) == 0 or f"unit{k}" in stopped:
                continue

            def rows(name: str, fill=None, act_rows=act_rows, ret_rows=ret_rows) -> np.ndarray:
                """``steps[name]`` of the unit's acting rows, then its return rows (``ret[name]``, or
                ``fill`` where a return row has none)."""
                parts = [steps[name][act_rows]]
                if len(ret_rows):
                    parts.append(ret[name][ret_rows] if fill is None else np.full(len(ret_rows), fill, parts[0].dtype))
                return np.concatenate(parts)

            obs, actions, old_logp = rows("obs"), rows("actions", 0), rows("logp")
            adv, returns = rows("adv"), rows("returns", 0)
            teacher = steps["teacher"][act_rows] if steps["teacher"] is not None else None
            if learned:
                is_act = np.arange(len(obs)) < len(act_rows)
                decided = np.concatenate([steps["decided"][act_rows], np.ones(len(ret_rows), bool)])
            order = self.rng.permutation(len(obs))
            for start in range(0, len(order), cfg.batch_size):
                sel = order[start:start + cfg.batch_size]
                x = self._minibatch(obs[sel], self._conv_units)
                if learned:  # the return head sits on the unit's features
                    h = net.encoder(x)
                    logits = nn.functional.linear(h, net.pi.weight, net.pi.bias)
                    values = nn.functional.linear(h, net.v.weight, net.v.bias).squeeze(-1)
                else:  # any unit with logits_and_value (route 2's mixture too)
                    logits, values = net.logits_and_value(x)
                old, norm_adv = torch.as_tensor(old_logp[sel]), normalise(torch.as_tensor(adv[sel]))
                if learned:
                    mask = torch.as_tensor(is_act[sel])
                    t = joint_ppo_terms(logits, values, self.return_heads[k](h).squeeze(-1),
                                        torch.as_tensor(actions[sel]), mask, torch.as_tensor(decided[sel]), old,
                                        norm_adv, torch.as_tensor(returns[sel]), cfg.clip_range, cfg.vf_coef,
                                        cfg.ent_coef)
                    acting, logp_acting = sel[is_act[sel]], t.logp_all[mask]
                else:
                    t = ppo_terms(logits, values, torch.as_tensor(actions[sel]), old, norm_adv,
                                  torch.as_tensor(returns[sel]), cfg.clip_range, cfg.vf_coef, cfg.ent_coef)
                    acting, logp_acting = sel, t.logp_all
                loss = t.loss
                if teacher is not None and len(acting):
                    kl = imitation_kl(torch.as_tensor(teacher[acting], dtype=torch.float32), logp_acting)
                    loss = loss + cfg.imitation_coef * kl
                    stats.add(f"unit{k}/imitation_kl", kl.item())
                    stats.add("imitation_kl", kl.item())
                self._step(loss, [net, self.return_heads[k]] if learned else [net], [self.optimizers[k]])
                stats.add_terms(f"unit{k}", t)
                if learned:
                    stats.add(f"unit{k}/return_prob", t.return_prob)
                stats.add("loss_units", loss.item())

    def _stacked_unit_epoch(self, steps: dict, stats: _Stats, stopped: set[str], route: dict | None = None) -> None:
        """:meth:`_unit_epoch` without return heads or imitation (``unit_update: stacked``), every unit's
        minibatch ``j`` in one grouped forward and backward (:func:`~synth.nets.policy.stacked_own_rows`,
        :func:`~synth.ppo.core.stacked_ppo_terms`): the same minibatches (each unit's own permutation, drawn
        in unit order as the loop draws them), each unit's gradient clipped by its own norm, the units' Adam
        steps as one fused call (:func:`_adam_together`), so the same arithmetic as the loop up to float
        summation order. With ``route`` (the router's calls, a router that :func:`~synth.nets.policy.stackable_router`)
        this is :meth:`_router_epoch` too: its permutation drawn after the units' (as the loop draws it), its
        minibatch ``j`` a block of the same forward and backward, its loss :meth:`_router_loss`, clipped by its
        own norm, stepped in the same fused call. The router's and the units' losses share no parameter, so
        the order of their steps within an epoch changes nothing."""
        cfg, bs = self.cfg, self.cfg.batch_size
        orders = {}
        for k in range(self.k):
            rows = np.flatnonzero(steps["units"] == k)
            if len(rows) and f"unit{k}" not in stopped:
                orders[k] = rows[self.rng.permutation(len(rows))]
        calls = self.rng.permutation(len(route["obs"])) if route is not None else np.zeros(0, np.int64)
        for start in range(0, max([len(calls), *(len(o) for o in orders.values())]), bs):
            active = [k for k, o in orders.items() if start < len(o)]
            idx = calls[start:start + bs]
            if not active:  # the router's last minibatches, past every unit's
                self._router_minibatch(route, idx, stats)
                continue
            sel = [orders[k][start:start + bs] for k in active]
            n = max(len(idx), *(len(s) for s in sel))
            padded = np.stack([np.pad(s, (0, n - len(s))) for s in sel])  # padding rows: masked out
            pick = lambda name: torch.as_tensor(steps[name][padded])  # noqa: E731
            nets = [self.specialists[k] for k in active]
            obs = steps["obs"][padded]
            if len(idx):
                (logits, values), (r_logits, r_values) = stacked_own_rows_and_router(
                    nets, self.router, torch.as_tensor(np.concatenate([obs, route["obs"][np.pad(idx, (0, n - len(idx)))][None]])))
            else:
                logits, values = stacked_own_rows(nets, torch.as_tensor(obs))
            t = stacked_ppo_terms(logits, values, pick("actions"), pick("logp"), pick("adv"), pick("returns"),
                                  torch.tensor([len(s) for s in sel]), cfg.clip_range, cfg.vf_coef, cfg.ent_coef)
            loss = t.loss
            modules = active + ([self.k] if len(idx) else [])  # the router's parameters and optimizer: index K
            if len(idx):
                loss = loss + self._router_loss(route, idx, r_logits[:len(idx)], r_values[:len(idx)], stats)
            self._step_together(loss, modules)
            for j, k in enumerate(active):
                for name in ("policy_loss", "value_loss", "entropy", "approx_kl", "clip_fraction"):
                    stats.add(f"unit{k}/{name}", getattr(t, name)[j])
                stats.add("loss_units", t.losses[j])

    def _step_together(self, loss: torch.Tensor, modules: list[int]) -> None:
        """One backward of ``loss`` (a sum of losses of disjoint ``modules``, indices into the trainer's
        parameter groups and optimizers), each module's gradient clipped by its own norm, their Adam steps
        as one fused call (:func:`_adam_together`)."""
        params = [self._params[m] for m in modules]
        for p in (p for ps in params for p in ps):
            p.grad = None
        loss.backward()
        grads = [p.grad for ps in params for p in ps]
        norms = torch.stack(torch._foreach_norm(grads)).split([len(ps) for ps in params])
        coefs = [(self.cfg.max_grad_norm / (torch.linalg.vector_norm(x) + 1e-6)).clamp(max=1.0) for x in norms]
        torch._foreach_mul_(grads, [c for c, ps in zip(coefs, params) for _ in ps])
        _adam_together([self.optimizers[m] for m in modules])

    @staticmethod
    def _minibatch(obs: np.ndarray, conv: bool) -> torch.Tensor:
        """A minibatch of observations as a net's input. For a conv net (``conv``) the same
        ``(N, H, W, C)`` float tensor laid out channels-first in memory, so that the encoder's
        permute to ``(N, C, H, W)`` is contiguous: oneDNN's convolutions, backward above all, run
        ~20% faster on it (205 rows, bench/bench_finetune.py); the forward is the same, gradients
        differ by float rounding (tests/ppo/test_infer.py)."""
        x = torch.as_tensor(obs)
        if conv:
            x = x.float().permute(0, 3, 1, 2).contiguous().permute(0, 2, 3, 1)
        return x

    def _router_epoch(self, route: dict, stats: _Stats) -> None:
        """One PPO epoch of the router over the rollout's completed calls, in minibatches."""
        order = self.rng.permutation(len(route["obs"]))
        for start in range(0, len(order), self.cfg.batch_size):
            self._router_minibatch(route, order[start:start + self.cfg.batch_size], stats)

    def _router_minibatch(self, route: dict, idx: np.ndarray, stats: _Stats) -> None:
        logits, values = self.router.logits_and_value(self._minibatch(route["obs"][idx], self._conv_router))
        self._step(self._router_loss(route, idx, logits, values, stats), [self.router], self.optimizers[self.k:])

    def _router_loss(self, route: dict, idx: np.ndarray, logits: torch.Tensor, values: torch.Tensor,
                     stats: _Stats) -> torch.Tensor:
        """The router's loss on the calls ``idx`` from its ``logits`` and ``values`` there: PPO's, the load
        balance term and the trainer's ``router_loss``; its diagnostics go to ``stats``."""
        cfg = self.cfg
        choices = torch.as_tensor(route["choices"][idx])
        t = ppo_terms(logits, values, choices, torch.as_tensor(route["logp"][idx]),
                      normalise(torch.as_tensor(route["adv"][idx])), torch.as_tensor(route["returns"][idx]),
                      cfg.clip_range, cfg.vf_coef, cfg.ent_coef)
        probs = t.logp_all.exp()
        balance = balance_loss(choices, probs, self.k)
        loss = t.loss + cfg.balance_coef * balance
        if self.router_loss is not None:
            extra = self.router_loss(probs, choices)
            loss = loss + extra
            stats.add("router_extra_loss", extra.item())
        stats.add_terms("router", t)
        stats.add("loss_router", loss.item())
        stats.add("balance", balance.item())
        return loss

    def _step(self, loss: torch.Tensor, modules: list[nn.Module], optimizers: list) -> None:
        for opt in optimizers:
            opt.zero_grad(set_to_none=True)
        loss.backward()
        if len(modules) == 1:
            nn.utils.clip_grad_norm_(modules[0].parameters(), self.cfg.max_grad_norm, foreach=True)
        else:  # a unit and its return head: one norm over both, as one module
            nn.utils.clip_grad_norm_([p for m in modules for p in m.parameters()], self.cfg.max_grad_norm, foreach=True)
        for opt in optimizers:
            opt.step()


def _adam_together(optimizers: list[torch.optim.Adam]) -> None:
    """``opt.step()`` of each optimizer, as one fused Adam call over all their parameters where they share
    their hyper-parameters and every parameter has its state (each parameter's step reads only its own
    gradient, moments and step count, so one call over the union is the same arithmetic as one per
    optimizer, in one call's overhead); otherwise each optimizer's own step."""
    groups = [g for opt in optimizers for g in opt.param_groups]
    keys = ("lr", "betas", "eps", "weight_decay", "amsgrad", "maximize", "fused", "decoupled_weight_decay")
    hyper = {tuple(g.get(name) for name in keys) for g in groups}
    params = [p for g in groups for p in g["params"] if p.grad is not None]
    states = [opt.state.get(p) for opt in optimizers for g in opt.param_groups for p in g["params"] if p.grad is not None]
    lr, (beta1, beta2), eps, weight_decay, amsgrad, maximize, fused, decoupled = next(iter(hyper))
    if len(hyper) != 1 or not fused or amsgrad or decoupled or not all(states):  # the first step makes the state
        for opt in optimizers:
            opt.step()
        return
    adam(params, [p.grad for p in params], [st["exp_avg"] for st in states], [st["exp_avg_sq"] for st in states], [],
         [st["step"] for st in states], fused=True, amsgrad=False, beta1=beta1, beta2=beta2, lr=lr,
         weight_decay=weight_decay, eps=eps, maximize=maximize)  # the fused kernel counts the steps itself


class _Stats:
    """Running means of named scalars over minibatches and epochs."""

    def __init__(self):
        self.sums: dict[str, float] = {}
        self.counts: dict[str, int] = {}
        self.fixed: dict[str, float] = {}

    def set(self, name: str, value: float) -> None:
        self.fixed[name] = value

    def add(self, name: str, value: float) -> None:
        self.sums[name] = self.sums.get(name, 0.0) + value
        self.counts[name] = self.counts.get(name, 0) + 1

    def add_terms(self, prefix: str, t) -> None:
        for name in ("policy_loss", "value_loss", "entropy", "approx_kl", "clip_fraction"):
            self.add(f"{prefix}/{name}", getattr(t, name))

    def mean(self, name: str) -> float:
        return self.sums[name] / self.counts[name] if self.counts.get(name) else float("-inf")

    def absorb(self, other: _Stats) -> None:
        for name, value in other.sums.items():
            self.sums[name] = self.sums.get(name, 0.0) + value
            self.counts[name] = self.counts.get(name, 0) + other.counts[name]

    def summary(self) -> dict[str, float]:
        out = {name: self.sums[name] / self.counts[name] for name in self.sums}
        for name in ("loss_units", "loss_router", "balance", "imitation_kl"):
            out.setdefault(name, 0.0)
        return {**out, **self.fixed}
