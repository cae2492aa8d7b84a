"""The store owns the run layout: the runs root, finished runs of a node, partial runs."""

from pathlib import Path

from synth.pipeline.runner import load_pipeline, run_pipeline
from synth.pipeline.store import RunWriter, Store, runs_root


def test_runs_root_order(monkeypatch):
    monkeypatch.delenv("SYNTH_RUNS", raising=False)
    assert runs_root() == Path("runs")
    assert runs_root(None, "from-file") == Path("from-file")
    monkeypatch.setenv("SYNTH_RUNS", "from-env")
    assert runs_root(None, "from-file") == Path("from-env")
    assert runs_root("from-cli", "from-file") == Path("from-cli")


def test_pipeline_root_follows_the_same_order(toy_pipeline, tmp_path, monkeypatch):
    toy_pipeline.write_text(toy_pipeline.read_text() + f"root: {tmp_path / 'file-root'}\n")
    monkeypatch.delenv("SYNTH_RUNS", raising=False)
    assert load_pipeline(str(toy_pipeline)).store.root == tmp_path / "file-root"
    monkeypatch.setenv("SYNTH_RUNS", str(tmp_path / "env-root"))
    assert load_pipeline(str(toy_pipeline)).store.root == tmp_path / "env-root"
    assert load_pipeline(str(toy_pipeline), root=str(tmp_path / "cli")).store.root == tmp_path / "cli"


def test_node_runs_and_partials(toy_pipeline, tmp_path):
    root = tmp_path / "runs"
    first = run_pipeline(load_pipeline(str(toy_pipeline), root=str(root)), quiet=True)
    second = run_pipeline(load_pipeline(str(toy_pipeline), ["toy_count.n=6"], root=str(root)), quiet=True)
    store = Store(root)
    runs = store.node_runs("toy_count", "toy", "toy_count")
    assert [r.key for r in runs] == [first["toy_count"].key, second["toy_count"].key]
    assert store.node_runs("toy_count", "other-pipeline", "toy_count") == []
    assert store.partials() == []
    writer = RunWriter(store, "toy_count", "f" * 64, resumable=True)
    with writer:
        (writer.work / "half.txt").write_text("x")
        (partial,) = store.partials("toy_count")
        assert partial.running and partial.key_prefix == "f" * 16
    (partial,) = store.partials()
    assert not partial.running and partial.path == writer.work


def _interrupted_then_committed(tmp_path, exact: bool, kills: int):
    """A resumable run whose writer is left ``kills`` times (an interrupted process), then committed."""
    store = Store(tmp_path)
    for _ in range(kills):
        with RunWriter(store, "toy", "k" * 16, resumable=True) as writer:
            (writer.work / "partial.txt").write_text("half")
    with RunWriter(store, "toy", "k" * 16, resumable=True) as writer:
        assert writer.resumed is (kills > 0)
        (writer.work / "out.txt").write_text("done")
        return writer.commit({"stage": "toy", "key": "k" * 16}, exact_resume=exact)


def test_every_resume_is_counted_and_an_inexact_one_is_recorded_as_such(tmp_path):
    exact = _interrupted_then_committed(tmp_path / "a", exact=True, kills=2)
    assert exact.manifest["resumed"] == 2 and "resumes" not in exact.manifest
    inexact = _interrupted_then_committed(tmp_path / "b", exact=False, kills=1)
    assert inexact.manifest["resumed"] == 1 and inexact.manifest["resumes"] == 1
    never = _interrupted_then_committed(tmp_path / "c", exact=False, kills=0)
    assert "resumed" not in never.manifest and "resumes" not in never.manifest
    # the counter lives in the checkpoint folder, never in the run's file table
    assert [f["path"] for f in inexact.manifest["files"]] == ["out.txt", "partial.txt"]
