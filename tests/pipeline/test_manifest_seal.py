"""A manifest vouches for itself: its seal covers the key, node, config, inputs and file table, and
the folder it sits in must be its key's (issue 24: the store trusted what it read)."""

import json
import shutil

import pytest

from synth.errors import ArtifactError
from synth.pipeline.runner import load_pipeline, pipeline_status, run_pipeline
from synth.pipeline.store import manifest_seal

TWO_NODES = """\
seed: 0
stages:
  toy_count: {n: 5}
  toy_other: {stage: toy_count, n: 7}
"""


def _edit(manifest_path, change):
    m = json.loads(manifest_path.read_text())
    change(m)
    manifest_path.write_text(json.dumps(m))


def _state(pipe, node):
    return next(row for row in pipeline_status(pipe) if row.node == node)


def test_the_seal_covers_the_sealed_fields_and_nothing_else():
    m = {"stage": "s", "node": "n", "pipeline": "p", "key": "k", "config": {"a": 1}, "inputs": {}, "files": [],
         "metrics": {"x": 1}}
    assert manifest_seal(m) == manifest_seal({**m, "metrics": {"x": 2}, "duration_s": 3})
    for field, value in [("key", "k2"), ("node", "m"), ("files", [{"path": "a"}]), ("config", {"a": 2})]:
        assert manifest_seal({**m, field: value}) != manifest_seal(m), field


def test_an_emptied_file_table_with_a_deleted_artifact_is_corrupted_not_cached(toy_pipeline, tmp_path):
    pipe = load_pipeline(str(toy_pipeline), root=str(tmp_path))
    run = run_pipeline(pipe, quiet=True)["toy_count"]
    (run.path / "counts.npz").unlink()
    _edit(run.path / "manifest.json", lambda m: m.update(files=[]))
    row = _state(pipe, "toy_count")
    assert row.state == "corrupted" and "seal does not match" in row.detail
    with pytest.raises(ArtifactError, match=r"toy_count run \w+ at .* is corrupted \(the manifest's seal does not "
                                            r"match .*--force"):
        run_pipeline(pipe, quiet=True)
    assert run_pipeline(pipe, ["toy_count"], force=["toy_count"], quiet=True)["toy_count"].verify() == []


def test_two_swapped_run_folders_are_both_caught(tmp_path):
    path = tmp_path / "two.yaml"
    path.write_text(TWO_NODES)
    pipe = load_pipeline(str(path), root=str(tmp_path / "runs"))
    runs = run_pipeline(pipe, quiet=True)
    a, b = runs["toy_count"].path, runs["toy_other"].path
    shutil.move(a, a.with_name("swap"))
    shutil.move(b, a)
    shutil.move(a.with_name("swap"), b)
    for node, other in (("toy_count", "toy_other"), ("toy_other", "toy_count")):
        row = _state(pipe, node)
        assert row.state == "corrupted" and f"holds the manifest of toy_count run" in row.detail and other in row.detail


def test_garbage_in_one_manifest_names_that_run_and_the_mend(toy_pipeline, tmp_path):
    pipe = load_pipeline(str(toy_pipeline), root=str(tmp_path))
    runs = run_pipeline(pipe, quiet=True)
    (runs["toy_count"].path / "manifest.json").write_text("{not json")
    rows = {row.node: row for row in pipeline_status(pipe)}
    assert rows["toy_scale"].state == "cached"  # the other node's state is still shown
    assert rows["toy_count"].state == "corrupted"
    assert "cannot read" in rows["toy_count"].detail and "synth run toy_count -p toy --force" in rows["toy_count"].detail
    with pytest.raises(ArtifactError, match=r"toy_count run \w+: cannot read .*manifest.json.*--force"):
        run_pipeline(pipe, quiet=True)
    assert run_pipeline(pipe, ["toy_count"], force=["toy_count"], quiet=True)["toy_count"].verify() == []
