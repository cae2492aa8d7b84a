"""synth run -j N: every ready stage at once on worker processes; same keys and files as -j 1."""

import json
import os
import signal
import subprocess
import sys
import time

from synth.pipeline.children import process_tree, running, wait_gone
from synth.pipeline.runner import load_pipeline, run_pipeline
from synth.pipeline.scheduler import run_scheduled

GRID = """\
seed: 0
stages:
  count: {stage: toy_count, matrix: {seed: [0, 1], n: [2, 3]}}
  scale: {stage: toy_scale, matrix: {seed: [0, 1], n: [2, 3]}, inputs: {toy_count: count}, factor: 3}
"""
FAILING = """\
stages:
  a: {stage: toy_count, n: 2}
  bad: {stage: toy_fail, fail: true, inputs: {toy_count: a}}
  after_bad: {stage: toy_fail, inputs: {toy_count: bad}}
  good: {stage: toy_scale, inputs: {toy_count: a}}
"""


def synth(*args, env, timeout=240):
    return subprocess.run([sys.executable, "-m", "synth.cli", *args], env=env, capture_output=True, text=True,
                          timeout=timeout)


def file_table(pipe):
    return {n: (pipe.key(n), [(f["path"], f["sha256"]) for f in pipe.store.get(pipe.nodes[n].spec.name, pipe.key(n))
                              .manifest["files"]]) for n in pipe.nodes}


def test_two_workers_make_the_same_keys_and_files_as_one(tmp_path):
    (tmp_path / "grid.yaml").write_text(GRID)
    one = load_pipeline(str(tmp_path / "grid.yaml"), root=str(tmp_path / "j1"))
    run_pipeline(one, quiet=True)
    two = load_pipeline(str(tmp_path / "grid.yaml"), root=str(tmp_path / "j2"))
    seen = []
    sched = run_scheduled(two, None, jobs=2, display=lambda states: seen.append({n: s.state for n, s in states.items()}))
    assert {s.state for s in sched.states.values()} == {"done"}
    assert file_table(one) == file_table(two)
    assert sched.states["scale_n3_s1"].headline == "total=9"
    assert any(sum(v == "running" for v in states.values()) >= 2 for states in seen)  # ready stages ran side by side
    assert max(sum(v == "running" for v in states.values()) for states in seen) == 2  # never more than the workers
    again = run_scheduled(two, None, jobs=2)
    assert {s.state for s in again.states.values()} == {"cached"}


def test_one_worker_has_one_node_running_and_times_each_by_itself(tmp_path):
    # four ready stages on one worker: the others wait (are not handed to the pool's queue), so "running"
    # is one at a time and each one's elapsed time is its own run, not its wait behind the others
    (tmp_path / "grid.yaml").write_text(GRID.replace("n: [2, 3]", "n: [6, 7]") .replace(
        "count: {stage: toy_count,", "count: {stage: toy_count, sleep: 0.3,"))
    pipe = load_pipeline(str(tmp_path / "grid.yaml"), root=str(tmp_path / "runs"))
    seen = []
    sched = run_scheduled(pipe, None, jobs=1, display=lambda states: seen.append({n: s.state for n, s in states.items()}))
    assert {s.state for s in sched.states.values()} == {"done"}
    assert max(sum(v == "running" for v in states.values()) for states in seen) == 1
    assert any(list(states.values()).count("waiting") >= 3 and "running" in states.values() for states in seen)
    counts = [s for s in sched.states.values() if s.stage == "toy_count"]
    first, last = min(s.started for s in counts), max(s.ended for s in counts)
    for s in counts:  # a stage of n counts sleeps 0.3 n s; in the pool's queue it would be timed from the start
        took = s.ended - s.started
        assert took < 0.75 * (last - first), (s.node, took, last - first)
        run = pipe.store.get("toy_count", pipe.key(s.node))
        assert took >= run.manifest["duration_s"]


def test_a_free_worker_goes_on_with_a_begun_chain_before_it_starts_another(tmp_path):
    # on one worker, each count's scale (ready once its count is done) runs before the next count starts: a
    # time box that ends after two counts leaves two finished chains, not two counts and no scale
    (tmp_path / "grid.yaml").write_text(GRID)
    pipe = load_pipeline(str(tmp_path / "grid.yaml"), root=str(tmp_path / "runs"))
    sched = run_scheduled(pipe, None, jobs=1)
    started = sorted(sched.states.values(), key=lambda s: s.started)
    assert [s.stage for s in started] == ["toy_count", "toy_scale"] * 4
    for count, scale in zip(started[::2], started[1::2]):  # each scale right after its own count
        assert pipe.nodes[scale.node].inputs["toy_count"] == count.node


def test_failed_stage_stops_its_dependants_only(tmp_path, cli_env):
    (tmp_path / "fail.yaml").write_text(FAILING)
    out = synth("--quiet", "run", "-j", "2", "-p", str(tmp_path / "fail.yaml"), env=cli_env)
    assert out.returncode == 1
    assert ("synth: error: failed: bad (RuntimeError: toy_fail was told to fail); not run, an input failed: after_bad"
            in out.stderr.splitlines())
    status = json.loads(synth("status", "--json", "-p", str(tmp_path / "fail.yaml"), env=cli_env).stdout)
    assert {n["node"]: n["state"] for n in status["nodes"]} == {"a": "cached", "bad": "missing", "after_bad": "missing",
                                                               "good": "cached"}


def _held(root, hold_at):
    """The toy_hold stages of the runs folder ``root`` held at step ``hold_at`` (their checkpoint says so)."""
    held = 0
    for state in (root / "toy_hold").glob(".work-*/.ckpt/state.json"):
        try:
            held += json.loads(state.read_text())["i"] == hold_at
        except (OSError, ValueError):  # replaced right now
            pass
    return held


def _sigterm_once_two_are_held(pipeline, cli_env, hold_at):
    """``synth run -j 2`` on ``pipeline`` (toy_hold stages held at ``hold_at``), SIGTERMed once two of its
    stages are held there, both at once mid-stage however busy the machine: ``(returncode, stderr, the
    processes of its tree still running once it exited)``. Every wait is for an event; the bounds (minutes)
    only end a hung run."""
    args = [sys.executable, "-m", "synth.cli", "--quiet", "run", "-j", "2", "-p", str(pipeline)]
    proc = subprocess.Popen(args, env=cli_env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    tree = {}
    try:
        end = time.monotonic() + 300
        while _held(pipeline.parent / "runs", hold_at) < 2:
            assert proc.poll() is None, f"synth exited {proc.returncode}: {proc.stderr.read()[-2000:]}"
            assert time.monotonic() < end, "no two stages held within 300 s"
            time.sleep(0.05)
        tree = process_tree(proc.pid)  # the scheduler, its two workers and the pool's helpers
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=120)
        return proc.returncode, err, wait_gone(tree, 60)
    finally:
        for pid in running({**tree, **process_tree(proc.pid)}):
            os.kill(pid, signal.SIGKILL)
        proc.wait()


def test_sigterm_stops_all_workers_and_stages_resume(tmp_path, cli_env):
    hold = tmp_path / "go"
    (tmp_path / "slow.yaml").write_text(f"stages:\n  c1: {{stage: toy_hold, n: 20, hold: {hold}, hold_at: 5}}\n"
                                        f"  c2: {{stage: toy_hold, n: 20, hold: {hold}, hold_at: 5, seed: 1}}\n")
    code, err, left = _sigterm_once_two_are_held(tmp_path / "slow.yaml", cli_env, hold_at=5)
    assert code == 130 and "interrupted" in err, err
    assert not left, f"left running after synth exited: {left}"
    assert "Traceback" not in err, err
    status = json.loads(synth("status", "--json", "-p", str(tmp_path / "slow.yaml"), env=cli_env).stdout)
    assert {n["state"] for n in status["nodes"]} == {"interrupted"}  # nothing finished
    hold.touch()
    out = synth("--quiet", "run", "-j", "2", "-p", str(tmp_path / "slow.yaml"), env=cli_env)
    assert out.returncode == 0, out.stderr
    resumed = [json.loads(p.read_text())["metrics"]["resumed_from"] for p in (tmp_path / "runs" / "toy_hold")
               .glob("*/manifest.json")]
    assert resumed == [5, 5]  # each stage went on from its checkpoint


def test_sigterm_starts_no_queued_stage(tmp_path, cli_env):
    # -j 2 with five ready stages: two run, three wait; after SIGTERM no worker may go on to a waiting one
    # (it would checkpoint its first step at once: it sleeps nowhere). Once the process pool's own queue
    # held them (the pool could hand a third to a busy worker); now the scheduler holds them back
    (tmp_path / "queue.yaml").write_text("".join(f"  c{i}: {{stage: toy_hold, n: 20, hold: {tmp_path / 'never'}, "
                                                 f"hold_at: 5, seed: {i}}}\n" for i in range(5))
                                         .join(["stages:\n", ""]))
    code, err, left = _sigterm_once_two_are_held(tmp_path / "queue.yaml", cli_env, hold_at=5)
    assert code == 130 and "interrupted" in err, err
    assert not left, f"left running after synth exited: {left}"  # nothing can start a stage any more
    status = json.loads(synth("status", "--json", "-p", str(tmp_path / "queue.yaml"), env=cli_env).stdout)
    assert sorted(n["state"] for n in status["nodes"]) == ["interrupted"] * 2 + ["missing"] * 3, status


def test_dry_run_version_and_status_json(tmp_path, cli_env):
    (tmp_path / "grid.yaml").write_text(GRID)
    dry = synth("run", "-j", "2", "--dry-run", "-p", str(tmp_path / "grid.yaml"), env=cli_env)
    lines = dry.stdout.splitlines()
    assert len(lines) == 8 and lines[0].split() == ["would", "run", "count_n2_s0", "no", "previous", "run"]
    assert not (tmp_path / "runs").exists()
    assert synth("--version", env=cli_env).stdout.startswith("synth 0.")
    bad = synth("run", "-j", "0", "-p", str(tmp_path / "grid.yaml"), env=cli_env)
    assert bad.returncode == 2 and bad.stderr.strip() == "synth: error: -j expects a positive number of workers, got 0"
    status = json.loads(synth("status", "--json", "-p", str(tmp_path / "grid.yaml"), env=cli_env).stdout)
    row = next(n for n in status["nodes"] if n["node"] == "scale_n3_s1")
    assert row["axes"] == {"n": 3, "seed": 1} and row["matrix"] == "scale" and row["state"] == "missing"
    assert len(row["key"]) == 64


def test_display_live_table_and_plain_lines():
    import io

    from synth.pipeline.scheduler import Display, NodeState

    states = {"a": NodeState("a", "toy_count", "running", started=time.time() - 3), "b": NodeState("b", "toy_scale")}
    live = io.StringIO()
    table = Display(live, live=True)
    table(states)
    states["a"].state, states["a"].ended, states["a"].headline = "done", time.time(), "total=10"
    table(states)
    frames = live.getvalue().split("\x1b[3F")  # the second frame moves up over the first's 3 lines
    assert len(frames) == 2 and "a                            running         3s" in frames[0]
    assert "a                            done            3s  total=10" in frames[1]
    plain = io.StringIO()
    lines = Display(plain, live=False)
    lines(states)
    lines(states)  # nothing changed: nothing written
    assert plain.getvalue().splitlines() == ["synth: a: done in 3s  total=10", "synth: b: waiting"]


def test_stages_declare_their_cpu_needs():
    from synth.pipeline.registry import get_stage
    from synth.teacher.config import TeacherConfig

    teacher = get_stage("teacher")
    assert teacher.cpus(TeacherConfig(vec_env="subproc", n_envs=4)) == 4
    assert teacher.cpus(TeacherConfig(env_workers=0)) == 1 and get_stage("toy_count").cpus(None) == 1
    assert teacher.cpus(TeacherConfig(env_workers=1)) == 2  # a forked env worker on a core of its own
    assert teacher.cpus(TeacherConfig(load="zoo/x.zip", env_workers=1)) == 1  # a loaded teacher trains nothing
