"""`tensorboard --logdir runs/` names each training run after its node: `<stage>/<key>/tb/<node>`."""

import pytest

pytestmark = pytest.mark.slow


def test_tensorboard_lists_runs_by_node(tiny_runs):
    from tensorboard.backend.event_processing.plugin_event_multiplexer import EventMultiplexer

    pipe, runs = tiny_runs
    mux = EventMultiplexer().AddRunsFromDirectory(str(pipe.store.root))  # what `tensorboard --logdir` loads
    names = set(mux.Runs())
    for node in ("teacher", "finetune"):
        rel = runs[node].path.relative_to(pipe.store.root)
        assert any(name.startswith(f"{rel}/tb/{node}") for name in names), (node, sorted(names))
    mux.Reload()
    finetune = next(name for name in names if name.startswith(f"{runs['finetune'].path.relative_to(pipe.store.root)}/tb/"))
    assert "train/train_success" in mux.PluginRunToTagToContent("scalars")[finetune]  # its scalars, as the scalars tab


def test_a_report_under_the_runs_root_links_its_runs_logs_by_node(tiny_runs, tmp_path):
    from tensorboard.backend.event_processing.plugin_event_multiplexer import EventMultiplexer

    from synth.report.core import build_report

    pipe, _ = tiny_runs
    dest = build_report(pipe).parent
    mux = EventMultiplexer().AddRunsFromDirectory(str(dest / "tb"))
    assert set(mux.Runs()) == {"teacher", "finetune"}  # node names alone
    assert f"`tensorboard --logdir {dest / 'tb'}`" in (dest / "REPORT.md").read_text()
    assert set(build_report(pipe).parent.joinpath("tb").iterdir()) == {dest / "tb" / "teacher", dest / "tb" / "finetune"}
    assert not (build_report(pipe, tmp_path).parent / "tb").exists()  # a committed report holds no links into runs/
