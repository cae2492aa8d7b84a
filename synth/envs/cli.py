"""``synth env browser`` / ``synth env files``: run a few episodes and record what the agent saw.

``synth env browser ...`` (:func:`add_env_parser` adds it to ``synth``'s sub-commands); it also
runs alone:

    python -m synth.envs.cli browser --episodes 1 --record out/ --task form --policy scripted
    python -m synth.envs.cli files --episodes 1 --record out/ --task copy --level 1

``--record DIR`` writes, per episode, ``DIR/episode_000/frame_0000.png`` ... (the full
viewport with the cursor drawn, and the observation the policy got, side by side when it is
a crop), ``steps.jsonl`` (action, reward, url, success, warning per step) and a
``summary.json`` for the run.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path

import numpy as np

from synth.errors import SynthError, did_you_mean

log = logging.getLogger(__name__)


def add_env_parser(subparsers) -> argparse.ArgumentParser:
    """Add ``env`` (with its ``browser`` sub-command) to an argparse ``subparsers`` object.

    Args:
        subparsers: The result of ``parser.add_subparsers()``.

    Returns:
        The ``env`` parser; its ``fn`` default is :func:`run_env_command`.
    """
    env = subparsers.add_parser("env", help="run an interface environment and record it")
    kinds = env.add_subparsers(dest="env_kind", required=True, metavar="KIND")
    b = kinds.add_parser("browser", help="BrowserEnv on a real Chromium")
    b.add_argument("--task", default="form",
                   help="explore | form | navigate | select | miniwob (with --miniwob-task), or a MiniWoB++ id "
                        "such as BrowserEnv-MiniWoB-click-button-v0")
    b.add_argument("--miniwob-task", default=None,
                   help="the MiniWoB++ page with --task miniwob (click-test, click-button, enter-text, ...)")
    b.add_argument("--level", type=int, default=0, help="difficulty level (0 = easiest)")
    b.add_argument("--policy", default="scripted", help="random | scripted")
    b.add_argument("--episodes", type=int, default=1, help="episodes to run (>= 1)")
    b.add_argument("--seed", type=int, default=0, help="seed of the first episode (>= 0)")
    b.add_argument("--observation-mode", default=None,
                   help="full | zoomed | both (default: zoomed; for miniwob the id's own, full)")
    b.add_argument("--action-mode", default="relative", help="relative | absolute")
    b.add_argument("--max-steps", type=int, default=None,
                   help="steps before truncation (>= 1; default: the task's)")
    b.add_argument("--start-url", default=None, help="a local HTML file or folder to start on")
    b.add_argument("--record", type=Path, default=None, help="folder for frames and steps")
    _add_files_parser(kinds)
    env.set_defaults(fn=run_env_command)
    return env


def _add_files_parser(kinds) -> None:
    """``synth env files``: FilesEnv on a real pcmanfm (same flags as ``browser``)."""
    f = kinds.add_parser("files", help="FilesEnv on a real file manager (pcmanfm on Xvfb)")
    f.add_argument("--task", default="open",
                   help="open | select | copy | move | rename | delete | mkdir | find")
    f.add_argument("--level", type=int, default=0, help="difficulty level (0 = easiest)")
    f.add_argument("--policy", default="scripted", help="random | scripted")
    f.add_argument("--episodes", type=int, default=1)
    f.add_argument("--seed", type=int, default=0)
    f.add_argument("--observation-mode", default="zoomed", help="full | zoomed | both")
    f.add_argument("--action-mode", default="relative", help="relative | absolute")
    f.add_argument("--max-steps", type=int, default=None)
    f.add_argument("--record", type=Path, default=None, help="folder for frames and steps")


def run_files_command(args: argparse.Namespace) -> int:
    """``synth env files``: run FilesEnv episodes; returns the exit status (2 for a user error)."""
    from synth.envs.files import FilesEnv
    from synth.envs.files.agents import RandomAgent, ScriptedAgent

    msg = _check("policy", args.policy, ("random", "scripted")) or _check_counts(args)
    if msg:
        print(f"synth env files: {msg}", file=sys.stderr)
        return 2
    try:
        env = FilesEnv(task=args.task, level=args.level, observation_mode=args.observation_mode,
                       action_mode=args.action_mode, max_steps=args.max_steps)
    except SynthError as exc:
        print(f"synth env files: {exc}", file=sys.stderr)
        return 2
    agent = RandomAgent(env, seed=args.seed) if args.policy == "random" else ScriptedAgent(env)
    return _run_and_record(env, agent, args)


def _check(kind: str, value: str, choices: tuple[str, ...]) -> str | None:
    if value in choices:
        return None
    return f"unknown {kind} {value!r}; expected one of {list(choices)}.{did_you_mean(value, choices)}"


def _check_counts(args: argparse.Namespace) -> str | None:
    """A message naming the first count option below its least value, or None."""
    # unchecked, --episodes -1 runs range(-1), nothing, and exits 0 as if it had worked
    for option, value, least in (
        ("--episodes", args.episodes, 1),
        ("--max-steps", args.max_steps, 1),
        ("--seed", args.seed, 0),
    ):
        if value is not None and value < least:
            return f"{option} must be >= {least}, got {value}."
    return None


def _resolve_miniwob(args: argparse.Namespace, names: tuple[str, ...]) -> str | None:
    """``--task BrowserEnv-MiniWoB-<name>-v0`` becomes ``--task miniwob --miniwob-task <name>``; checks the
    page name. Returns an error line or None."""
    task = args.task
    if task.startswith("BrowserEnv-MiniWoB-"):
        name = task.removeprefix("BrowserEnv-MiniWoB-").removesuffix("-v0")
        if args.miniwob_task not in (None, name):
            return f"--task {task} and --miniwob-task {args.miniwob_task} name two pages."
        args.task, args.miniwob_task = "miniwob", name
    elif task != "miniwob":
        if args.miniwob_task is not None:
            return f"--miniwob-task needs --task miniwob, got --task {task}."
        return None
    args.miniwob_task = args.miniwob_task or "click-test"
    return _check("MiniWoB++ task", args.miniwob_task, names)


def run_env_command(args: argparse.Namespace) -> int:
    """Run the episodes of ``args``; returns the exit status (2 for a user error)."""
    if args.env_kind == "files":
        return run_files_command(args)
    from synth.envs import BROWSER_VARIANTS, MINIWOB_NAMES
    from synth.envs.browser import BrowserEnv
    from synth.envs.browser.agents import MiniWoBScriptedAgent, RandomAgent, ScriptedAgent
    from synth.envs.browser.tasks import TASK_NAMES

    checks = [_resolve_miniwob(args, MINIWOB_NAMES), _check("task", args.task, TASK_NAMES),
              _check("policy", args.policy, ("random", "scripted")), _check_counts(args)]
    for msg in checks:
        if msg:
            print(f"synth env browser: {msg}", file=sys.stderr)
            return 2
    if args.policy == "scripted" and args.task == "explore":
        print("synth env browser: the scripted policy needs a goal task "
              "(form, navigate, select or miniwob); use --policy random for explore.", file=sys.stderr)
        return 2
    kwargs = dict(task=args.task, level=args.level, observation_mode=args.observation_mode or "zoomed",
                  action_mode=args.action_mode, max_steps=args.max_steps,
                  start_url=args.start_url)
    if args.task == "miniwob":  # the registered id's page geometry (the 160 x 210 task area, 8 px nudges)
        kwargs = {**BROWSER_VARIANTS[f"BrowserEnv-MiniWoB-{args.miniwob_task}-v0"],
                  **{k: v for k, v in kwargs.items() if k != "observation_mode" or args.observation_mode}}
    try:
        env = BrowserEnv(**kwargs)
    except SynthError as exc:  # a bad option value, a missing Chromium
        print(f"synth env browser: {exc}", file=sys.stderr)
        return 2
    if args.policy == "random":
        agent = RandomAgent(env, seed=args.seed)
    elif args.task == "miniwob":
        agent = MiniWoBScriptedAgent(env)
    else:
        agent = ScriptedAgent(env)
    return _run_and_record(env, agent, args)


def _run_and_record(env, agent, args: argparse.Namespace) -> int:
    """Run ``args.episodes`` episodes of ``agent``, recording them under ``args.record``."""
    from synth.envs.browser.agents import run_episode

    results = []
    try:
        for ep in range(args.episodes):
            recorder = _Recorder(args.record / f"episode_{ep:03d}") if args.record else None
            res = run_episode(env, agent, seed=args.seed + ep,
                              on_step=recorder.on_step(env) if recorder else None)
            if recorder:
                recorder.close()
            results.append(res)
            print(f"episode {ep}: success={res['success']} steps={res['steps']} "
                  f"return={res['return']:.2f}")
    finally:
        env.close()
    summary = {
        "task": args.task, "level": args.level, "policy": args.policy,
        **({"miniwob_task": args.miniwob_task} if args.task == "miniwob" else {}),
        "episodes": len(results),
        "success_rate": float(np.mean([r["success"] for r in results])) if results else 0.0,
        "results": results,
    }
    if args.record:
        args.record.mkdir(parents=True, exist_ok=True)
        (args.record / "summary.json").write_text(json.dumps(summary, indent=2))
        print(f"recorded {len(results)} episode(s) under {args.record}/")
    return 0


class _Recorder:
    """Writes one episode's frames (PNG) and steps (JSON lines)."""

    def __init__(self, folder: Path):
        self.folder = folder
        folder.mkdir(parents=True, exist_ok=True)
        self.steps = open(folder / "steps.jsonl", "w")
        self.t = 0

    def on_step(self, env):
        from PIL import Image

        names = env.unwrapped.codec.names()

        def record(obs, info, action, reward):
            frame = env.render() if env.render_mode else env.unwrapped.render()
            panels = [frame]
            crops = [obs] if isinstance(obs, np.ndarray) else list(obs.values())
            for c in crops:
                if c.shape != frame.shape:
                    scale = max(1, frame.shape[0] // (2 * c.shape[0]))
                    big = np.kron(c, np.ones((scale, scale, 1), dtype=np.uint8))
                    pad = np.full((frame.shape[0], big.shape[1], 3), 40, np.uint8)
                    pad[: big.shape[0]] = big[: frame.shape[0]]
                    panels.append(pad)
            Image.fromarray(np.concatenate(panels, axis=1)).save(
                self.folder / f"frame_{self.t:04d}.png"
            )
            if action is None:
                act = None
            elif np.ndim(action) == 0:
                act = names[int(action)]
            else:
                act = [int(v) for v in np.asarray(action)[:2]] + [names[int(np.asarray(action)[2])]]
            where = info["url"] if "url" in info else info.get("path", "")
            row = {"t": self.t, "action": act, "reward": float(reward), "url": where,
                   "is_success": bool(info["is_success"]), "cursor": list(info["cursor"]),
                   "warning": info["warning"]}
            self.steps.write(json.dumps(row) + "\n")
            self.t += 1

        return record

    def close(self):
        self.steps.close()


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``python -m synth.envs.cli``."""
    parser = argparse.ArgumentParser(prog="python -m synth.envs.cli")
    sub = parser.add_subparsers(dest="command", required=True)
    add_env_parser(sub)
    # Standalone, the ``env`` level is implicit: ``python -m synth.envs.cli browser ...``.
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] != "env":
        argv = ["env"] + argv
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    return args.fn(args)


if __name__ == "__main__":
    sys.exit(main())
