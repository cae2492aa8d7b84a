"""``--set`` with a path into a stage's config: ``teacher.curriculum.0.steps=5000``."""

from __future__ import annotations

import subprocess
import sys

import pytest

from synth.errors import ConfigError
from synth.pipeline.config import set_nested
from synth.pipeline.runner import load_pipeline
from synth.teacher.config import KEYCORRIDOR_CURRICULUM

# The teacher's curriculum left at its default (three KeyCorridor phases) and set in the file.
DEFAULT_CURRICULUM = """\
stages:
  teacher: {env_id: MiniGrid-KeyCorridorS3R3-v0}
"""
ONE_PHASE = """\
stages:
  teacher:
    env_id: MiniGrid-KeyCorridorS3R1-v0
    curriculum:
      - {env_id: MiniGrid-KeyCorridorS3R1-v0, steps: 40000}
"""


@pytest.fixture
def pipeline(tmp_path):
    def write(text: str) -> str:
        path = tmp_path / "p.yaml"
        path.write_text(text)
        return str(path)

    return write


def test_set_reaches_into_a_list_of_phases(pipeline, tmp_path):
    path = pipeline(ONE_PHASE)
    before = load_pipeline(path, root=str(tmp_path))
    after = load_pipeline(path, ["teacher.curriculum.0.steps=5000"], root=str(tmp_path))
    assert after.nodes["teacher"].config.curriculum[0].steps == 5000
    assert after.nodes["teacher"].config.total_timesteps == 5000
    assert after.key("teacher") != before.key("teacher")
    # the same config written in the file gives the same key
    written = load_pipeline(pipeline(ONE_PHASE.replace("40000", "5000")), root=str(tmp_path))
    assert written.key("teacher") == after.key("teacher")
    # a glob over node names takes a path too
    globbed = load_pipeline(path, ["teach*.curriculum.0.steps=5000"], root=str(tmp_path))
    assert globbed.key("teacher") == after.key("teacher")


def test_set_reaches_into_a_default_the_file_leaves_alone(pipeline, tmp_path):
    pipe = load_pipeline(pipeline(DEFAULT_CURRICULUM), ["teacher.curriculum.2.steps=7"], root=str(tmp_path))
    phases = pipe.nodes["teacher"].config.curriculum
    assert phases[:2] == KEYCORRIDOR_CURRICULUM[:2]
    assert phases[2].env_id == KEYCORRIDOR_CURRICULUM[2].env_id and phases[2].steps == 7


@pytest.mark.parametrize(
    "override, message",
    [
        ("teacher.curriculum.1.steps=5", r"^--set teacher.curriculum.1.steps: index 1 is out of range; "
                                         r"`curriculum` has 1 item\(s\) \(0..0\)$"),
        ("teacher.curriculum.first.steps=5", r"^--set teacher.curriculum.first.steps: `curriculum` is a list; "
                                             r"expected an index 0..0, got `first`$"),
        ("teacher.curriculum.0.stpes=5", r"^unknown key `teacher.curriculum\[0\].stpes`. Did you mean: `steps`\?"),
        ("teacher.t_max.limit=5", r"^--set teacher.t_max.limit: `t_max` is 200, not a mapping or a list"),
        ("teacher.curriculum.0.steps=0", r"curriculum: steps of MiniGrid-KeyCorridorS3R1-v0 must be positive, got 0"),
    ],
)
def test_bad_path_is_one_config_error(pipeline, tmp_path, override, message):
    path = pipeline(ONE_PHASE.replace("    curriculum:", "    t_max: 200\n    curriculum:"))
    with pytest.raises(ConfigError, match=message):
        load_pipeline(path, [override], root=str(tmp_path))


def test_set_nested_on_plain_data():
    data = {"a": [{"b": 1}, {"b": 2}], "c": {}}
    set_nested(data, "a.1.b", 3)
    set_nested(data, "c.d.e", 4)
    set_nested(data, "a.0", {"b": 0})
    assert data == {"a": [{"b": 0}, {"b": 3}], "c": {"d": {"e": 4}}}
    with pytest.raises(ConfigError, match=r"^--set x.a.2.b: index 2 is out of range"):
        set_nested(data, "a.2.b", 5, where="x")
    with pytest.raises(ConfigError, match="`a` is an empty list"):
        set_nested({"a": []}, "a.0", 5)


def test_cli_set_into_the_curriculum(pipeline, tmp_path):
    path = pipeline(ONE_PHASE)
    cmd = [sys.executable, "-m", "synth.cli", "status", "-p", path, "--root", str(tmp_path / "runs")]
    out = subprocess.run(cmd + ["--set", "teacher.curriculum.0.steps=5000"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    # the key status prints is the key of the overridden config, not of the file's
    overridden = load_pipeline(path, ["teacher.curriculum.0.steps=5000"], root=str(tmp_path)).key("teacher")
    assert overridden[:12] in out.stdout
    assert load_pipeline(path, root=str(tmp_path)).key("teacher")[:12] not in out.stdout
    bad = subprocess.run(cmd + ["--set", "teacher.curriculum.4.steps=5000"],
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2
    assert bad.stderr.strip().splitlines() == [
        "synth: error: --set teacher.curriculum.4.steps: index 4 is out of range; "
        "`curriculum` has 1 item(s) (0..0)"
    ]
