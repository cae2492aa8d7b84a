"""synth inspect KEY --trace out.json: an evaluate/demo run's call traces as Chrome trace-event JSON."""

import json

import pytest

from synth.cli import main
from synth.pipeline.runner import load_pipeline, run_pipeline


@pytest.fixture(scope="module")
def demo_run(tmp_path_factory):
    root = tmp_path_factory.mktemp("demo_runs")
    pipe = load_pipeline("demo", ["demo.episodes=3"], root=str(root))
    return root, run_pipeline(pipe, quiet=True)["demo"]


def test_trace_export_is_chrome_trace_event_json(demo_run, tmp_path, capsys):
    root, run = demo_run
    out = tmp_path / "trace.json"
    assert main(["inspect", run.key[:12], "--root", str(root), "--trace", str(out)]) == 0
    assert "wrote" in capsys.readouterr().out
    trace = json.loads(out.read_text())
    traces = json.loads(run.file("traces.json").read_text())
    events = trace["traceEvents"]
    calls = [e for e in events if e["ph"] == "X"]
    assert len(calls) == sum(len(ep["calls"]) for ep in traces) > 0
    for e in calls:
        assert set(e) >= {"name", "ph", "ts", "dur", "pid", "tid", "args"}
        assert isinstance(e["ts"], int) and isinstance(e["dur"], int) and e["dur"] >= 0
        assert e["args"]["unit"] == e["name"] and isinstance(e["args"]["depth"], int)
        assert e["args"]["return"] in {"voluntary", "forced", "episode_end"}
    assert {e["tid"] for e in calls} == {ep["episode"] for ep in traces}  # one track per episode
    names = {e["tid"]: e["args"]["name"] for e in events if e["ph"] == "M" and e["name"] == "thread_name"}
    assert names == {ep["episode"]: f"episode {ep['episode']}" for ep in traces}
    for e in calls:  # every callee lies inside a call one level up on its track: the nesting Perfetto draws
        if e["args"]["depth"] > 0:
            assert any(p["tid"] == e["tid"] and p["args"]["depth"] == e["args"]["depth"] - 1
                       and p["ts"] <= e["ts"] and e["ts"] + e["dur"] <= p["ts"] + p["dur"] for p in calls)
    first = traces[0]["calls"][0]
    assert calls[0]["ts"] == first["start_step"] * 1000 and calls[0]["dur"] == first["duration"] * 1000


def test_trace_export_of_a_run_without_traces_is_one_line(tmp_path, toy_pipeline, capsys):
    run = run_pipeline(load_pipeline(str(toy_pipeline), root=str(tmp_path / "runs")), quiet=True)["toy_count"]
    code = main(["inspect", run.key[:12], "--root", str(tmp_path / "runs"), "--trace", str(tmp_path / "t.json")])
    assert code == 2
    assert capsys.readouterr().err.strip() == (f"synth: error: toy_count run {run.key[:12]} has no traces.json; "
                                               "--trace exports the call traces of an evaluate (or demo) run")
