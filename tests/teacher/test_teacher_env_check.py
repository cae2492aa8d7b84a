"""An env the teacher stage cannot take, or an env_id its curriculum never trains on, is refused when the
pipeline is loaded: one line on stderr, exit 2, before anything runs (issue 26)."""

import subprocess
import sys

import pytest

from synth.errors import ConfigError
from synth.teacher.config import CurriculumPhase, TeacherConfig

TINY = "tests/data/tiny.yaml"


def _cli(tmp_path, *sets):
    args = [a for s in sets for a in ("--set", s)]
    return subprocess.run([sys.executable, "-m", "synth.cli", "run", "teacher", "-p", TINY, "--dry-run",
                           "--root", str(tmp_path / "runs"), *args], capture_output=True, text=True, timeout=300)


def test_an_env_the_teacher_cannot_take_is_one_line_at_load(tmp_path):
    out = _cli(tmp_path, "teacher.env_id=CartPole-v1")
    assert out.returncode == 2 and out.stdout == ""
    assert out.stderr.strip().splitlines() == [
        "synth: error: teacher: env_id: CartPole-v1 (Box(4,) float32 observations, Discrete(2) actions) is not an "
        "env the teacher "
        "stage takes: it trains MiniGrid envs (MiniGrid-<task>-v0 or <task>, e.g. KeyCorridorS3R1) through their "
        "7x7x3 egocentric view; train a policy graph on any Box/Discrete env with synth.PPO (docs/LIBRARY.md)"]
    assert not (tmp_path / "runs").exists()


def test_an_env_id_its_curriculum_never_trains_on_is_one_line_at_load(tmp_path):
    out = _cli(tmp_path, "teacher.env_id=KeyCorridorS3R2")
    assert out.returncode == 2
    assert out.stderr.strip().splitlines() == [
        "synth: error: teacher: curriculum: trains on MiniGrid-KeyCorridorS3R1-v0 but env_id is MiniGrid-KeyCorridorS3R2-v0 "
        "(validation, the reference and every later stage run on env_id): set both, e.g. --set "
        "teacher.curriculum.0.env_id=KeyCorridorS3R2"]
    both = _cli(tmp_path, "teacher.env_id=KeyCorridorS3R2", "teacher.curriculum.0.env_id=KeyCorridorS3R2")
    assert both.returncode == 0, both.stderr


def test_the_config_checks_themselves():
    with pytest.raises(ConfigError, match=r"^curriculum: CartPole-v1 \(Box\(4,\) float32 observations, Discrete\(2\) actions\) is not an env the teacher stage takes"):
        CurriculumPhase("CartPole-v1", 10)
    # a curriculum that trains on the target among other envs is fine (S3R1 validated, S3R1 -> S3R3 trained)
    assert TeacherConfig(env_id="KeyCorridorS3R1").env_id == "KeyCorridorS3R1"
    assert TeacherConfig(env_id="KeyCorridorS3R2", load="zoo/x.zip").load  # a loaded teacher trains nothing
