#!/usr/bin/env python
"""Mutation drill over the training and distillation maths (issue #25).

Each mutant is a one-line change of the kind real bugs are (a sign, a swapped pair, a dropped
term). For each, the drill edits a *copy* of the committed tree (``git archive HEAD`` of ``synth/``,
``tests/`` and ``pyproject.toml`` into a temporary folder: the working tree, which others edit and
test, is never touched), runs the mutant's room's fast tests there (``pytest -x -q``, with the copy
first on ``PYTHONPATH``, under a time limit), restores the file (in ``finally``: also on Ctrl-C or a
timeout) and reports whether a test failed (caught) or all passed (survived). A room's value tests of
issue #25 (its ``*_loss_values.py`` files) run first, so the first failing test says whether they
catch the mutant; with ``--old`` the room's other tests also run alone (what caught it before #25).

Usage::

    .venv/bin/python scripts/mutation_drill.py                 # every mutant, a table on stdout
    .venv/bin/python scripts/mutation_drill.py --old issue --out reports/mutation/drill.md
    .venv/bin/python scripts/mutation_drill.py --only clip2x-unit minmax-unit --old all

A mutant whose original line is not found (exactly once, or at its ``occurrence``) is reported as
``not applied`` rather than silently skipped: the list must follow the code.
"""

from __future__ import annotations

import argparse
import os
import re
import shlex
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

#: The fast tests of each room (what a change to that room's code should be caught by), issue #25's
#: value and wiring tests first (pytest runs the files in the order given).
ROOMS = {
    "teacher": ["tests/teacher/test_teacher_loss_values.py", "tests/teacher/test_teacher_ppo.py"],
    "ppo": ["tests/ppo/test_ppo_loss_values.py", "tests/ppo/test_ppo_core.py", "tests/ppo/test_trainer.py"],
    "routing": ["tests/routing/test_routing_loss_values.py", "tests/routing/test_routing_core.py"],
    "distill": ["tests/distill/test_distill_loss_values.py", "tests/distill/test_distill_core.py"],
}
#: The room's tests from before issue #25.
OLD = {room: [f for f in files if not f.endswith("_loss_values.py")] for room, files in ROOMS.items()}


@dataclass(frozen=True)
class Mutant:
    id: str
    origin: str  # "issue" (the list) or "own"
    room: str
    file: str
    original: str  # text of one line (a substring of it)
    mutated: str  # what replaces ``original`` in that line
    occurrence: int | None = None  # 1-based, where ``original`` is on several lines
    note: str = ""


M = Mutant
MUTANTS = [
    # -- the list ------------------------------------------------------------------------
    M("clip2x-unit", "issue", "ppo", "synth/ppo/core.py",
      "ratio.clamp(1 - clip_range, 1 + clip_range) * adv", "ratio.clamp(1 - 2 * clip_range, 1 + 2 * clip_range) * adv",
      1, "PPO clip range doubled (ppo_terms: units, router, monolithic, soft MoE)"),
    M("clip2x-joint", "issue", "ppo", "synth/ppo/core.py",
      "ratio.clamp(1 - clip_range, 1 + clip_range) * adv", "ratio.clamp(1 - 2 * clip_range, 1 + 2 * clip_range) * adv",
      2, "PPO clip range doubled (joint_ppo_terms: units with return heads)"),
    M("clip2x-teacher", "issue", "teacher", "synth/teacher/training.py",
      "advantages * torch.clamp(ratio, 1 - clip_range, 1 + clip_range)",
      "advantages * torch.clamp(ratio, 1 - 2 * clip_range, 1 + 2 * clip_range)", None,
      "PPO clip range doubled (teacher)"),
    M("minmax-unit", "issue", "ppo", "synth/ppo/core.py",
      "policy = -torch.min(ratio * adv,", "policy = -torch.max(ratio * adv,", 1,
      "min -> max in the surrogate (ppo_terms)"),
    M("minmax-joint", "issue", "ppo", "synth/ppo/core.py",
      "policy = -torch.min(ratio * adv,", "policy = -torch.max(ratio * adv,", 2,
      "min -> max in the surrogate (joint_ppo_terms)"),
    M("minmax-teacher", "issue", "teacher", "synth/teacher/training.py",
      "policy_loss = -torch.min(advantages * ratio,", "policy_loss = -torch.max(advantages * ratio,", None,
      "min -> max in the surrogate (teacher)"),
    M("no-norm-units", "issue", "ppo", "synth/ppo/update.py",
      "normalise(torch.as_tensor(adv[sel]))", "torch.as_tensor(adv[sel])", None,
      "per-minibatch advantage normalisation removed from the units' update"),
    M("balance-sign", "issue", "ppo", "synth/ppo/update.py",
      "loss = t.loss + cfg.balance_coef * balance", "loss = t.loss - cfg.balance_coef * balance", None,
      "load-balancing term's sign flipped in the router's loss"),
    M("usage-unattached", "issue", "routing", "synth/routing/stage.py",
      "top_k=cfg.top_k, config=cfg.trainer_config(), router_loss=penalty,",
      "top_k=cfg.top_k, config=cfg.trainer_config(), router_loss=None,", None,
      "route 2's usage penalty never attached to the router's loss"),
    M("kl-reverse-distill", "issue", "distill", "synth/distill/core.py",
      "kl = (teacher_probs * (log_p - F.log_softmax(student_logits, dim=-1))).sum(-1)",
      "kl = (F.softmax(student_logits, dim=-1) * (F.log_softmax(student_logits, dim=-1) - log_p)).sum(-1)", None,
      "distillation KL(teacher||student) -> KL(student||teacher)"),
    M("kl-reverse-imitation", "issue", "ppo", "synth/ppo/core.py",
      "return (teacher_probs * (p.log() - logp_all)).sum(-1).mean()",
      "return (logp_all.exp() * (logp_all - p.log())).sum(-1).mean()", None,
      "imitation KL(teacher||unit) -> KL(unit||teacher)"),
    M("no-class-weights", "issue", "distill", "synth/distill/core.py",
      "F.cross_entropy(net(x_all[i]), y_all[i], weight=weight)", "F.cross_entropy(net(x_all[i]), y_all[i])", None,
      "router's inverse-frequency class weights dropped"),
    M("beta-branches-update", "issue", "ppo", "synth/ppo/core.py",
      "torch.where(is_action, F.logsigmoid(-return_logit), F.logsigmoid(return_logit))",
      "torch.where(is_action, F.logsigmoid(return_logit), F.logsigmoid(-return_logit))", None,
      "return head: log beta / log(1 - beta) swapped at the update"),
    M("beta-branches-collect", "issue", "ppo", "synth/ppo/trainer.py",
      "logp_ret, logp_stay = bernoulli_logp(", "logp_stay, logp_ret = bernoulli_logp(", None,
      "return head: log beta / log(1 - beta) swapped at collection"),
    M("termination-adv-sign", "issue", "ppo", "synth/ppo/update.py",
      '"adv": (v_router - v_unit)', '"adv": (v_unit - v_router)', None,
      "termination advantage's sign flipped"),
    # -- our own -----------------------------------------------------------------------------------
    M("entropy-sign", "own", "ppo", "synth/ppo/core.py",
      "PPOTerms(loss=policy + vf_coef * value - ent_coef * entropy", "PPOTerms(loss=policy + vf_coef * value + ent_coef * entropy",
      None, "entropy bonus becomes a penalty (ppo_terms)"),
    M("joint-value-all-rows", "own", "ppo", "synth/ppo/core.py",
      "value = (act * (values - returns) ** 2).sum() / n_act", "value = ((values - returns) ** 2).mean()", None,
      "value loss also on return rows (which have no target)"),
    M("approx-kl-k1", "own", "ppo", "synth/ppo/core.py",
      "approx_kl = ((ratio - 1) - log_ratio).mean().item()", "approx_kl = (-log_ratio).mean().item()", 1,
      "approx KL: k3 -> k1 estimator (drives target_kl)"),
    M("balance-f-over-k", "own", "ppo", "synth/ppo/core.py",
      "f = torch.bincount(choices, minlength=k).float() / len(choices)",
      "f = torch.bincount(choices, minlength=k).float() / k", None, "balance: f_i divided by K, not by the calls"),
    M("normalise-no-std", "own", "ppo", "synth/ppo/core.py",
      "return (adv - adv.mean()) / (adv.std() + 1e-8)", "return adv - adv.mean()", None,
      "advantage normalisation only centres"),
    M("imitation-coef-dropped", "own", "ppo", "synth/ppo/update.py",
      "loss = loss + cfg.imitation_coef * kl", "loss = loss + kl", None, "imitation term without its coefficient"),
    M("no-norm-router", "own", "ppo", "synth/ppo/update.py",
      'normalise(torch.as_tensor(route["adv"][idx]))', 'torch.as_tensor(route["adv"][idx])', None,
      "advantage normalisation removed from the router's update"),
    M("hook-detached", "own", "ppo", "synth/ppo/update.py",
      "extra = self.router_loss(probs, choices)", "extra = self.router_loss(probs.detach(), choices)", None,
      "router hook (usage penalty) added without its gradient"),
    M("stay-logp-not-stored", "own", "ppo", "synth/ppo/trainer.py",
      'buf["logp"][t, i] += logp_stay', 'buf["logp"][t, i] += 0.0', None,
      "collection forgets log(1 - beta) of a step whose head went on"),
    M("router-clip2x-call", "own", "ppo", "synth/ppo/update.py",
      "cfg.clip_range, cfg.vf_coef, cfg.ent_coef)", "2 * cfg.clip_range, cfg.vf_coef, cfg.ent_coef)", 2,
      "the router's ppo_terms called with twice the clip range"),
    M("usage-weights-swapped", "own", "routing", "synth/routing/core.py",
      "return coef * (underuse_weight * under + overuse_weight * over).sum()",
      "return coef * (overuse_weight * under + underuse_weight * over).sum()", None,
      "usage penalty: under/overuse weights swapped"),
    M("switch-penalty-sign", "own", "routing", "synth/routing/stage.py",
      "call.reward -= float(p)", "call.reward += float(p)", None, "switching penalty paid as a bonus"),
    M("switch-across-episodes", "own", "routing", "synth/routing/stage.py",
      "last[call.env] = -1 if call.episode_end else call.choice", "last[call.env] = call.choice", None,
      "switching penalty charged across an episode boundary"),
    M("topk-not-renormalised", "own", "routing", "synth/ppo/pools.py",
      "return idx, F.log_softmax(top, dim=-1)", "return idx, F.log_softmax(router_logits, dim=-1).gather(1, idx)",
      None, "soft top-k weights not renormalised over the k units"),
    M("mixture-value-mean", "own", "routing", "synth/ppo/pools.py",
      "return mixed, (log_w.exp() * values).sum(1), idx, log_w", "return mixed, values.mean(1), idx, log_w", None,
      "mixture value: plain mean of the units' values, not weighted"),
    M("inverse-freq-is-freq", "own", "distill", "synth/distill/core.py",
      "return np.where(counts > 0, len(labels) / (k * np.maximum(counts, 1)), 0.0)",
      "return np.where(counts > 0, counts / len(labels), 0.0)", None, "class weights = frequency, not its inverse"),
    M("kl-weights-ignored", "own", "distill", "synth/distill/core.py",
      "return (kl * weights).sum() / weights.sum()", "return kl.mean()", None, "weighted KL ignores its weights"),
    M("switch-not-applied", "own", "routing", "synth/routing/stage.py",
      'if self.cfg.method == "hard" and self.cfg.switch_penalty > 0:',
      'if self.cfg.method == "hard" and self.cfg.switch_penalty < 0:',
      None, "route 2's loop never applies the switching penalty"),
    M("specialists-on-all-frames", "own", "distill", "synth/distill/stage.py",
      "m_tr, m_val = train & (labels == r), val & (labels == r)", "m_tr, m_val = train, val", None,
      "every specialist distilled on all of D, not on its D_k"),
    M("router-ce-smoothed", "own", "routing", "synth/routing/core.py",
      "loss = F.cross_entropy(router(obs[idx]), targets[idx])",
      "loss = F.cross_entropy(router(obs[idx]), targets[idx], label_smoothing=0.5)", None,
      "route_distill: the router's cross-entropy with label smoothing"),
    M("graph-grad-clip-10x", "own", "ppo", "synth/ppo/update.py",
      "nn.utils.clip_grad_norm_(modules[0].parameters(), self.cfg.max_grad_norm, foreach=True)",
      "nn.utils.clip_grad_norm_(modules[0].parameters(), 10 * self.cfg.max_grad_norm, foreach=True)", None,
      "GraphPPO: gradient clipped at 10x max_grad_norm"),
    M("head-grad-not-clipped", "own", "ppo", "synth/ppo/update.py",
      "nn.utils.clip_grad_norm_([p for m in modules for p in m.parameters()], self.cfg.max_grad_norm",
      "nn.utils.clip_grad_norm_([p for p in modules[0].parameters()], self.cfg.max_grad_norm", None,
      "GraphPPO: a unit's return head left out of its gradient norm"),
    M("teacher-grad-clip-10x", "own", "teacher", "synth/teacher/training.py",
      "torch.nn.utils.clip_grad_norm_(policy.parameters(), self.max_grad_norm)",
      "torch.nn.utils.clip_grad_norm_(policy.parameters(), 10 * self.max_grad_norm)", None,
      "teacher: gradient clipped at 10x max_grad_norm"),
    M("route-config-clip", "own", "routing", "synth/routing/config.py",
      "clip_range=self.clip_range,", "clip_range=self.vf_coef,", None,
      "route 2's config hands the trainer another clip range"),
    M("gae-no-lambda", "own", "ppo", "synth/ppo/core.py",
      "running = delta + gamma * lam * inside * running", "running = delta + gamma * inside * running", None,
      "unit-local GAE without lambda (pinned before issue 25)"),
    M("teacher-entropy-sign", "own", "teacher", "synth/teacher/training.py",
      "loss = policy_loss + self.ent_coef * entropy_loss + self.vf_coef * value_loss",
      "loss = policy_loss - self.ent_coef * entropy_loss + self.vf_coef * value_loss", None,
      "teacher: entropy bonus becomes a penalty"),
    M("teacher-no-norm", "own", "teacher", "synth/teacher/training.py",
      "advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)", "advantages = advantages", None,
      "teacher: per-minibatch advantage normalisation removed"),
    M("teacher-value-detached", "own", "teacher", "synth/teacher/training.py",
      "value_loss = F.mse_loss(data.returns, values_pred)", "value_loss = F.mse_loss(data.returns, data.old_values)",
      None, "teacher: value loss on the stored values (same number at the first minibatch, no gradient)"),
    M("teacher-vf-from-ent", "own", "teacher", "synth/teacher/training.py",
      "vf_coef=cfg.vf_coef,", "vf_coef=cfg.ent_coef,", None, "teacher: config's value coefficient mis-wired"),
]


def copy_tree(dest: Path) -> str:
    """The committed tree (synth/, tests/, pyproject.toml) into ``dest``; returns HEAD's commit."""
    commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=REPO, check=True, capture_output=True,
                            text=True).stdout.strip()
    archive = subprocess.run(["git", "archive", commit, "synth", "tests", "pyproject.toml"], cwd=REPO, check=True,
                             capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(dest)], input=archive, check=True)
    return commit


def apply(root: Path, m: Mutant) -> tuple[str, int]:
    """The mutated text of ``m.file`` and the (1-based) line changed; ValueError if not found as expected."""
    text = (root / m.file).read_text()
    lines = text.splitlines(keepends=True)
    hits = [i for i, line in enumerate(lines) if m.original in line]
    if m.occurrence is None and len(hits) != 1:
        raise ValueError(f"{len(hits)} lines hold the original text (expected 1)")
    if m.occurrence is not None and len(hits) < m.occurrence:
        raise ValueError(f"{len(hits)} lines hold the original text (expected occurrence {m.occurrence})")
    i = hits[0 if m.occurrence is None else m.occurrence - 1]
    lines[i] = lines[i].replace(m.original, m.mutated, 1)
    return "".join(lines), i + 1


def run_tests(root: Path, files: list[str], timeout: float) -> tuple[str, str, float]:
    """``pytest -x -q`` on ``files`` in the copy: ``(verdict, first failing test or reason, seconds)``."""
    env = {**os.environ, "PYTHONPATH": str(root), "PYTHONDONTWRITEBYTECODE": "1", "MPLBACKEND": "Agg"}
    cmd = ["nice", "-n", "5", sys.executable, "-m", "pytest", "-x", "-q", "-rfE", "-p", "no:cacheprovider",
           "-m", "not slow", *files]
    start = time.perf_counter()
    try:
        out = subprocess.run(cmd, cwd=root, env=env, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return "caught (timeout)", f"no result in {timeout:.0f} s", time.perf_counter() - start
    wall = time.perf_counter() - start
    if out.returncode == 0:
        return "survived", "", wall
    failed = re.findall(r"^(?:FAILED|ERROR) (\S+)", out.stdout, re.M)
    if out.returncode == 1 and failed:
        return "caught", failed[0].split("/")[-1], wall
    return f"caught (rc {out.returncode})", (failed[0].split("/")[-1] if failed else out.stdout.strip()[-120:]), wall


def check_import(root: Path) -> None:
    env = {**os.environ, "PYTHONPATH": str(root)}
    where = subprocess.run([sys.executable, "-c", "import synth; print(synth.__file__)"], cwd=root, env=env,
                           check=True, capture_output=True, text=True).stdout.strip()
    if not Path(where).resolve().is_relative_to(root.resolve()):
        raise SystemExit(f"the copy is not the synth imported ({where}); the drill would test the working tree")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--only", nargs="*", help="mutant ids to run (default: all)")
    ap.add_argument("--old", choices=["issue", "all"],
                    help="also run the room's tests from before issue 25 alone: for the issue's mutants, or all")
    ap.add_argument("--timeout", type=float, default=300.0, help="seconds per pytest run (default 300)")
    ap.add_argument("--out", help="also write the report (markdown) to this file")
    ap.add_argument("--list", action="store_true", help="list the mutants and exit")
    ap.add_argument("--check", action="store_true", help="apply each mutant to a copy, run nothing, and exit")
    args = ap.parse_args(argv)
    # a kill (SIGTERM) unwinds like Ctrl-C: the pytest child is killed, the file restored, the copy removed
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    mutants = [m for m in MUTANTS if not args.only or m.id in args.only]
    if args.only and len(mutants) != len(set(args.only)):
        raise SystemExit(f"unknown mutant ids: {sorted(set(args.only) - {m.id for m in MUTANTS})}")
    if args.list:
        for m in mutants:
            print(f"{m.id:24} {m.origin:5} {m.room:8} {m.file}: {m.note}")
        return 0
    rows = []
    with tempfile.TemporaryDirectory(prefix="mutation-drill-") as tmp:
        root = Path(tmp)
        commit = copy_tree(root)
        check_import(root)
        if args.check:
            bad = 0
            for m in mutants:
                try:
                    print(f"{m.id:24} {m.file}:{apply(root, m)[1]}")
                except ValueError as exc:
                    bad += 1
                    print(f"{m.id:24} {m.file}: NOT APPLIED: {exc}")
            return 1 if bad else 0
        rooms = sorted({m.room for m in mutants})
        print(f"copy of {commit[:10]} in {root}; baseline of rooms {', '.join(rooms)} ...", flush=True)
        baselines = {}
        for room in rooms:  # unmutated, every room's tests must pass, else nothing below means anything
            verdict, why, wall = run_tests(root, ROOMS[room], args.timeout)
            if verdict != "survived":
                raise SystemExit(f"baseline of room {room} fails ({why}): fix the tests before the drill")
            baselines[room] = wall
            print(f"  baseline {room}: passed in {wall:.1f} s", flush=True)
        for m in mutants:
            path = root / m.file
            pristine = path.read_text()
            try:
                mutated, line = apply(root, m)
            except ValueError as exc:
                rows.append((m, "?", "not applied", str(exc), 0.0, "", "", 0.0))
                print(f"{m.id}: not applied: {exc}", flush=True)
                continue
            try:
                path.write_text(mutated)
                verdict, why, wall = run_tests(root, ROOMS[m.room], args.timeout)
                wanted = args.old == "all" or (args.old == "issue" and m.origin == "issue")
                old = run_tests(root, OLD[m.room], args.timeout) if wanted else ("", "", 0.0)
            finally:
                path.write_text(pristine)
            rows.append((m, line, verdict, why, wall, *old))
            print(f"{m.id}: {verdict} {why} ({wall:.1f} s)" + (f"; old tests alone: {old[0]} {old[1]}" if args.old else ""),
                  flush=True)
    report = render(rows, commit, argv if argv is not None else sys.argv[1:], args.old, baselines)
    print(report)
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(report)
    return 0


def render(rows, commit: str, argv: list[str], old: bool, baselines: dict[str, float]) -> str:
    caught = sum(r[2].startswith("caught") for r in rows)
    by_new = sum(r[2].startswith("caught") and "_loss_values.py" in r[3] for r in rows)
    head = ["# Mutation drill", "",
            f"Made by `{shlex.join(['python', 'scripts/mutation_drill.py', *argv])}` on commit `{commit}`, "
            f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}: each mutant applied to a copy of that commit, "
            "the room's fast tests run with `pytest -x -q -m 'not slow'`, the file restored.", "",
            f"{caught} of {len(rows)} mutants caught by their room's fast tests, {by_new} of them by issue 25's "
            "value tests (which run first: the first failing test is one of theirs)"
            + (f"; of the {sum(bool(r[5]) for r in rows)} also run against the room's tests from before issue 25 "
               f"alone, {sum(r[5] == 'survived' for r in rows)} survive those." if old else "."),
            "",
            "Rooms' fast tests (unmutated: the wall time of one run, pytest's start included, on this machine "
            "as loaded then): " + "; ".join(f"{room}: {', '.join(Path(f).name for f in ROOMS[room])} ({wall:.0f} s)"
                                            for room, wall in baselines.items()), ""]
    cols = ["mutant", "from", "room", "where", "mutation", "room's fast tests", "first failing test", "s"]
    if old:
        cols += ["tests from before #25 alone", "first failing"]
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for m, line, verdict, why, wall, ov, owhy, _ in rows:
        cells = [m.id, m.origin, m.room, f"{m.file}:{line}", m.note, verdict, f"`{why}`" if why else "", f"{wall:.0f}"]
        if old:
            cells += [ov, f"`{owhy}`" if owhy else ""]
        lines.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
    return "\n".join(head + lines) + "\n"


if __name__ == "__main__":
    sys.exit(main())
