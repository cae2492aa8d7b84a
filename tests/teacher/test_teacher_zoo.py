"""The committed zoo teachers: intact, loadable by `teacher.load`, and competent."""

from __future__ import annotations

from pathlib import Path

import pytest

from synth.artifacts import load_json, sha256_file
from synth.teacher.core import evaluate
from synth.teacher.loading import load_policy

ZOO = Path(__file__).resolve().parents[2] / "zoo"
TEACHERS = sorted(p.parent for p in ZOO.glob("*/teacher.zip"))


@pytest.mark.slow
@pytest.mark.parametrize("folder", TEACHERS, ids=[p.name for p in TEACHERS])
def test_zoo_teacher_matches_its_manifest_and_still_succeeds(folder):
    manifest = load_json(folder / "manifest.json")
    listed = {f["path"]: f for f in manifest["files"]}
    assert sha256_file(folder / "teacher.zip") == listed["teacher.zip"]["sha256"]
    assert (folder / "teacher.zip").stat().st_size < 1_000_000
    m = manifest["metrics"]
    model = load_policy(f"zoo/{folder.name}/teacher.zip", m["env_id"], m["t_max"])  # repo-relative, as in YAML
    eps = evaluate(model.policy, m["env_id"], m["t_max"], 16, m["reference_mode"], seed=2_000_000)
    # 16 episodes of the 200-episode reference's seeds: within sampling noise of it.
    assert abs(eps.success_rate - m["success_reference"]) <= 0.3


def test_loaded_teacher_is_keyed_on_the_file_content_not_only_its_path(tmp_path):
    from synth.errors import ConfigError
    from synth.pipeline.runner import load_pipeline

    model = tmp_path / "teacher.zip"
    model.write_bytes((ZOO / "keycorridor-s3r3-seed0" / "teacher.zip").read_bytes())

    def keys() -> tuple[str, str]:
        p = load_pipeline("keycorridor", [f"teacher.load={model}"], root=str(tmp_path / "runs"))
        return p.key("teacher"), p.key("rollouts")

    first = keys()
    assert keys() == first
    model.write_bytes(model.read_bytes() + b"\0")  # same path, other content
    second = keys()
    assert second[0] != first[0] and second[1] != first[1]
    model.unlink()
    with pytest.raises(ConfigError, match="teacher.load: no such file"):
        keys()
