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
    assert args.env_kind == "browser" and args.episodes == 2 and callable(args.func)


def test_bad_choice_is_one_line_with_a_suggestion():
    proc = subprocess.run(
        [sys.executable, "-m", "synth.envs.cli", "browser", "--task", "frm"],
        capture_output=True, text=True, timeout=60,
    )
    assert proc.returncode == 2
    assert "Did you mean `form`?" in proc.stderr and "Traceback" not in proc.stderr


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
