"""An env the synthesis stages cannot take, or an env_id its curriculum never trains on, is refused when the
pipeline is loaded: one line on stderr, exit 2, before anything runs (issue 26). A Box/Discrete env of
gymnasium's own (CartPole-v1) is taken, with an MLP teacher."""

import subprocess
import sys

import pytest

from synth.errors import ConfigError
from synth.teacher.config import CurriculumPhase, TeacherConfig

TINY = "tests/data/tiny.yaml"
CARTPOLE = ("teacher.env_id=CartPole-v1", "teacher.curriculum.0.env_id=CartPole-v1", "teacher.architecture=mlp")


def _cli(tmp_path, *sets):
    args = [a for s in sets for a in ("--set", s)]
    return subprocess.run([sys.executable, "-m", "synth.cli", "run", "teacher", "-p", TINY, "--dry-run",
                           "--root", str(tmp_path / "runs"), *args], capture_output=True, text=True, timeout=300)


def test_an_env_the_stages_cannot_take_is_one_line_at_load(tmp_path):
    out = _cli(tmp_path, "teacher.env_id=Pendulum-v1")
    assert out.returncode == 2 and out.stdout == ""
    assert out.stderr.strip().splitlines() == [
        "synth: error: teacher: env_id: Pendulum-v1 (Box(3,) float32 observations, Box(-2.0, 2.0, (1,), float32) "
        "actions) is not an env the synthesis stages take: they need a Box observation and a Discrete action space"]
    assert not (tmp_path / "runs").exists()


def test_cartpole_is_taken_with_an_mlp_teacher_and_refused_with_the_cnn(tmp_path):
    ok = _cli(tmp_path, *CARTPOLE)
    assert ok.returncode == 0, ok.stderr
    cnn = _cli(tmp_path, *CARTPOLE[:2])
    assert cnn.returncode == 2
    assert cnn.stderr.strip().splitlines() == [
        "synth: error: teacher: architecture: cnn takes an image observation (H, W, C); CartPole-v1's is (4,): set "
        "architecture mlp"]


def test_an_env_id_its_curriculum_never_trains_on_is_one_line_at_load(tmp_path):
    out = _cli(tmp_path, "teacher.env_id=KeyCorridorS3R2")
    assert out.returncode == 2
    assert out.stderr.strip().splitlines() == [
        "synth: error: teacher: curriculum: trains on MiniGrid-KeyCorridorS3R1-v0 but env_id is MiniGrid-KeyCorridorS3R2-v0 "
        "(validation, the reference and every later stage run on env_id): set both, e.g. --set "
        "teacher.curriculum.0.env_id=KeyCorridorS3R2"]
    both = _cli(tmp_path, "teacher.env_id=KeyCorridorS3R2", "teacher.curriculum.0.env_id=KeyCorridorS3R2")
    assert both.returncode == 0, both.stderr
    cartpole = _cli(tmp_path, "teacher.env_id=CartPole-v1", "teacher.architecture=mlp")  # MiniGrid's curriculum
    assert cartpole.returncode == 2
    assert cartpole.stderr.strip().splitlines() == [
        "synth: error: teacher: curriculum: trains on MiniGrid-KeyCorridorS3R1-v0 but env_id is CartPole-v1 "
        "(validation, the reference and every later stage run on env_id): set both, e.g. --set "
        "teacher.curriculum.0.env_id=CartPole-v1"]


def test_the_config_checks_themselves():
    with pytest.raises(ConfigError, match=r"^curriculum: Blackjack-v1 \(Tuple\(Discrete\(32\), Discrete\(11\), "
                                          r"Discrete\(2\)\) observations, Discrete\(2\) actions\) is not an env the "
                                          r"synthesis stages take"):
        CurriculumPhase("Blackjack-v1", 10)
    with pytest.raises(ConfigError, match=r"^curriculum: BrowserEnv-v0 \(from synth\.envs\.browser\.env\) is not an "
                                          r"env the synthesis stages take: they take MiniGrid envs"):
        CurriculumPhase("BrowserEnv-v0", 10)
    assert CurriculumPhase("CartPole-v1", 10).env_id == "CartPole-v1"
    with pytest.raises(ConfigError, match=r"^architecture: nature takes an image observation \(C, H, W\); "
                                          r"CartPole-v1's is \(4,\): set architecture mlp$"):
        TeacherConfig(env_id="CartPole-v1", architecture="nature", curriculum=(CurriculumPhase("CartPole-v1", 10),))
    pixels = TeacherConfig(env_id="synth/VizdoomBasic-v0", architecture="nature",
                           curriculum=(CurriculumPhase("synth/VizdoomBasic-v0", 10),))
    assert pixels.architecture == "nature"
    # a curriculum that trains on the target among other envs is fine (S3R1 validated, S3R1 -> S3R3 trained)
    assert TeacherConfig(env_id="KeyCorridorS3R1").env_id == "KeyCorridorS3R1"
    assert TeacherConfig(env_id="KeyCorridorS3R2", load="zoo/x.zip").load  # a loaded teacher trains nothing
