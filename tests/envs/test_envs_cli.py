"""``synth env browser`` through its own entry point, in a subprocess (real Chromium)."""

import argparse
import json
import subprocess
import sys

import pytest

from synth.envs.cli import add_env_parser


def test_parser_wires_into_a_parent_cli():
    parser = argparse.ArgumentParser(prog="synth")
    add_env_parser(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["env", "browser", "--episodes", "2", "--policy", "random"])
    assert args.env_kind == "browser" and args.episodes == 2 and callable(args.fn)


def test_bad_choice_is_one_line_with_a_suggestion():
    proc = subprocess.run(
        [sys.executable, "-m", "synth.envs.cli", "browser", "--task", "frm"],
        capture_output=True, text=True, timeout=60,
    )
    assert proc.returncode == 2
    assert "Did you mean: `form`?" in proc.stderr and "Traceback" not in proc.stderr


def _refused_in_one_line(args: list[str], message: str) -> None:
    """``synth env browser ARGS`` exits 2 with one stderr line naming ``message``."""
    proc = subprocess.run([sys.executable, "-m", "synth.cli", "env", "browser", *args],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2, proc.stdout
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("synth env browser: ") and message in lines[0]


@pytest.mark.parametrize(
    "args, message",
    [
        (["--episodes", "-1"], "--episodes must be >= 1, got -1."),
        (["--episodes", "0"], "--episodes must be >= 1, got 0."),
        (["--max-steps", "0"], "--max-steps must be >= 1, got 0."),
        (["--seed", "-3"], "--seed must be >= 0, got -3."),
        (["--level", "-1"], "task 'form' has levels 0..4, got level=-1."),
        (["--observation-mode", "zoom"], "Did you mean: `zoomed`?"),
    ],
)
def test_bad_counts_and_values_are_refused_in_one_line(args, message):
    # through `synth env`, the way a user runs it; refused before any browser starts
    _refused_in_one_line(args, message)


@pytest.mark.browser
def test_record_writes_frames_a_person_can_look_at(tmp_path):
    out = tmp_path / "out"
    proc = subprocess.run(
        [sys.executable, "-m", "synth.envs.cli", "browser", "--episodes", "1", "--record",
         str(out), "--task", "form", "--policy", "scripted"],
        capture_output=True, text=True, timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["success_rate"] == 1.0
    frames = sorted((out / "episode_000").glob("frame_*.png"))
    steps = (out / "episode_000" / "steps.jsonl").read_text().splitlines()
    assert len(frames) == len(steps) == summary["results"][0]["steps"] + 1
    from PIL import Image

    assert Image.open(frames[0]).size[1] == 480
    assert json.loads(steps[-1])["is_success"] is True


@pytest.mark.parametrize(
    "args, message",
    [
        (["--task", "miniwob", "--miniwob-task", "clik-button"], "Did you mean: `click-button`?"),
        (["--task", "BrowserEnv-MiniWoB-enter-txt-v0"], "Did you mean: `enter-text`?"),
        (["--task", "form", "--miniwob-task", "click-button"], "--miniwob-task needs --task miniwob"),
        (["--task", "BrowserEnv-MiniWoB-click-test-v0", "--miniwob-task", "click-link"], "name two pages"),
    ],
)
def test_bad_miniwob_pages_are_refused_in_one_line(args, message):
    _refused_in_one_line(args, message)


@pytest.mark.browser
def test_miniwob_ids_run_and_record_with_the_scripted_agent(tmp_path):
    # the id form; --task miniwob --miniwob-task click-button resolves to the same (the refusals above check it)
    out = tmp_path / "out"
    proc = subprocess.run(
        [sys.executable, "-m", "synth.cli", "env", "browser", "--task", "BrowserEnv-MiniWoB-click-button-v0",
         "--policy", "scripted", "--episodes", "1",
         "--record", str(out)],
        capture_output=True, text=True, timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["task"] == "miniwob" and summary["miniwob_task"] == "click-button"
    assert summary["success_rate"] == 1.0 and summary["results"][0]["return"] > 0
    from PIL import Image

    frames = sorted((out / "episode_000").glob("frame_*.png"))
    assert Image.open(frames[0]).size == (160, 210)  # the registered id's task area, full frame
