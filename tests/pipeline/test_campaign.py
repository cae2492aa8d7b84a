"""Long campaigns: time-boxed runs (--until/--budget) and receipts (export, report, resume on a fresh root).

Real stores, real runs: the toy stages through the CLI in subprocesses, and the tiny synthesis chain
(tests/data/tiny.yaml) exported, wiped and resumed from its receipts.
"""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from synth.artifacts import load_json, save_json, sha256_file
from synth.pipeline.receipts import export_run
from synth.pipeline.runner import load_pipeline
from synth.pipeline.store import MANIFEST, RECEIPT, Store, manifest_seal
from synth.pipeline.timebox import EXIT_TIME_BOX, parse_duration

TINY = Path(__file__).parents[1] / "data" / "tiny.yaml"


def synth(*args, env, cwd=None):
    return subprocess.run([sys.executable, "-m", "synth.cli", *args], env=env, cwd=cwd,
                          capture_output=True, text=True, timeout=600)


def toy(tmp_path, body: str, name: str = "toy.yaml") -> Path:
    path = tmp_path / name
    path.write_text("seed: 0\nstages:\n" + body)
    return path


def manifests(root: Path, stage: str) -> list[dict]:
    return [load_json(p) for p in sorted((root / stage).glob(f"*/{MANIFEST}"))]


# --- time boxes -------------------------------------------------------------------------------------------


def test_budget_and_until_are_one_line_errors(tmp_path, cli_env):
    path = toy(tmp_path, "  toy_count: {n: 2}\n")
    for flags, match in ((["--budget", "soon"], "--budget: expected a duration"), (["--until", "25:00"], "not a time of day"),
                         (["--until", "2001-01-01T00:00"], "has already passed")):
        r = synth("run", "all", "-p", str(path), *flags, env=cli_env)
        assert r.returncode == 2 and match in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert parse_duration("1h30m") == 5400 and parse_duration("45") == 2700 and parse_duration("30s") == 30


def test_a_node_whose_previous_duration_does_not_fit_is_not_started(tmp_path, cli_env):
    path = toy(tmp_path, "  toy_count: {n: 4, sleep: 0.5}\n  toy_scale: {factor: 3}\n")
    assert synth("run", "all", "-p", str(path), "-q", env=cli_env).returncode == 0
    took = manifests(tmp_path / "runs", "toy_count")[0]["duration_s"]
    assert took >= 2.0
    # another seed: a new key, whose expected duration is the first run's (same config but its seed)
    r = synth("run", "all", "-p", str(path), "--set", "toy_count.seed=1", "--budget", "1s", env=cli_env)
    assert r.returncode == EXIT_TIME_BOX, r.stderr
    last = r.stderr.strip().splitlines()[-1]
    assert last.startswith("synth: time box until") and "2 not started" in last, last
    assert "toy_count: expected" in last and "same config but its seed" in last, last
    assert "toy_scale: an input did not finish in the time box" in last, last
    assert len(manifests(tmp_path / "runs", "toy_count")) == 1  # nothing ran
    # a box it fits in runs it, and the line says everything finished
    r = synth("run", "all", "-p", str(path), "--set", "toy_count.seed=1", "--budget", "10m", env=cli_env)
    assert r.returncode == 0, r.stderr
    assert "2 finished (2 run now, 0 cached or receipts)" in r.stderr.strip().splitlines()[-1]


def test_a_declared_estimate_keeps_a_node_from_starting(tmp_path, cli_env):
    path = tmp_path / "toy.yaml"
    path.write_text("seed: 0\nestimates: {'toy_c*': 10h}\nstages:\n  toy_count: {n: 2}\n")
    r = synth("run", "all", "-p", str(path), "--budget", "6h", "-j", "2", env=cli_env)
    assert r.returncode == EXIT_TIME_BOX and "declared estimate `toy_c*`" in r.stderr, r.stderr
    assert not (tmp_path / "runs" / "toy_count").exists() or not manifests(tmp_path / "runs", "toy_count")
    path.write_text("seed: 0\nestimates: {toy_count: soon}\nstages:\n  toy_count: {n: 2}\n")
    r = synth("run", "all", "-p", str(path), env=cli_env)
    assert r.returncode == 2 and "estimates.toy_count: expected a duration" in r.stderr, r.stderr


def test_a_node_queued_behind_another_is_timed_when_it_would_start(tmp_path, cli_env):
    # -j 1, two ready stages declared at 12 s each in a 30 s box: both fit at the start, but the first runs
    # 20 s, so when the worker is free the second no longer fits and is not started (handed to the pool at
    # the start, as it once was, it would have started late and been stopped at the deadline)
    path = tmp_path / "toy.yaml"
    path.write_text("seed: 0\nestimates: {'toy_*': 12s}\nstages:\n  toy_a: {stage: toy_count, n: 100, sleep: 0.2}\n"
                    "  toy_b: {stage: toy_count, n: 3, seed: 1}\n")
    r = synth("run", "all", "-p", str(path), "--budget", "30s", "-j", "1", env=cli_env)
    assert r.returncode == EXIT_TIME_BOX, r.stderr
    last = r.stderr.strip().splitlines()[-1]
    # toy_b's reason: its 12 s no longer fit, or (toy_a slowed past the box by a busy machine) the box had ended
    assert "1 not started (toy_b: " in last, last
    status = json.loads(synth("status", "-p", str(path), "--json", env=cli_env).stdout)
    assert {n["node"]: n["state"] for n in status["nodes"]}["toy_b"] == "missing"  # never started, no work folder


def test_the_deadline_stops_a_resumable_stage_and_the_next_run_resumes_it_exactly(tmp_path, cli_env):
    body = "  toy_count: {n: 400, sleep: 0.05}\n  toy_scale: {factor: 3}\n"
    path = toy(tmp_path, body)
    r = synth("run", "all", "-p", str(path), "--budget", "8s", env=cli_env)
    assert r.returncode == EXIT_TIME_BOX, r.stderr
    last = r.stderr.strip().splitlines()[-1]
    assert "1 stopped for the time box" in last and "(toy_count)" in last and "1 not started" in last, last
    root = tmp_path / "runs"
    work = next((root / "toy_count").glob(".work-*"))
    reached = load_json(work / ".ckpt" / "state.json")["i"]
    assert 0 < reached < 400
    assert load_json(work / ".ckpt" / "elapsed.json")["seconds"] > 0  # the session's time, for the next estimate
    status = json.loads(synth("status", "-p", str(path), "--json", env=cli_env).stdout)
    assert {n["node"]: n["state"] for n in status["nodes"]} == {"toy_count": "interrupted", "toy_scale": "missing"}

    r = synth("run", "all", "-p", str(path), "-q", env=cli_env)
    assert r.returncode == 0, r.stderr
    (m,) = manifests(root, "toy_count")
    assert m["metrics"]["resumed_from"] >= reached and m["resumed"] == 1
    assert m["duration_total_s"] > m["duration_s"]
    # the same bytes as a run never stopped
    fresh = dict(cli_env, SYNTH_RUNS=str(tmp_path / "fresh"))
    assert synth("run", "all", "-p", str(path), "-q", "--set", "toy_count.sleep=0", env=fresh).returncode == 0
    (f,) = manifests(tmp_path / "fresh", "toy_count")
    assert {x["path"]: x["sha256"] for x in m["files"]} == {x["path"]: x["sha256"] for x in f["files"]}


# --- receipts ---------------------------------------------------------------------------------------------


def test_export_writes_manifests_and_small_outputs_only(tmp_path, cli_env):
    path = toy(tmp_path, "  toy_count: {n: 3}\n  toy_scale: {factor: 3}\n  toy_fail: {}\n")
    assert synth("run", "toy_scale", "-p", str(path), "-q", env=cli_env).returncode == 0
    r = synth("receipts", "export", "-p", str(path), "--out", str(tmp_path / "receipts"), env=cli_env)
    assert r.returncode == 0, r.stderr
    assert "2 of 3 nodes (2 written, 0 unchanged)" in r.stdout and "not finished, no receipt (1): toy_fail" in r.stdout
    root, out = tmp_path / "runs", tmp_path / "receipts"
    for stage in ("toy_count", "toy_scale"):
        (run_dir,) = [p for p in (root / stage).iterdir() if not p.name.startswith(".")]
        dest = out / stage / run_dir.name
        assert sha256_file(dest / MANIFEST) == sha256_file(run_dir / MANIFEST)  # verbatim: its seal still vouches
        assert not list(dest.glob("*.npz"))
        receipt = load_json(dest / RECEIPT)
        assert receipt["included"] == [] and set(receipt["omitted"]) == {p.name for p in run_dir.glob("*.npz")}
        assert "weights or arrays" in next(iter(receipt["omitted"].values()))
    index = load_json(out / "index.json")
    assert set(index["nodes"]) == {"toy_count", "toy_scale"} and index["missing"] == ["toy_fail"]
    r = synth("receipts", "export", "-p", str(path), "--out", str(out), env=cli_env)
    assert "(0 written, 2 unchanged)" in r.stdout, r.stdout  # incremental


def test_the_size_cap_leaves_big_small_outputs_out(tmp_path):
    from synth.pipeline.runner import cached_run, run_pipeline

    path = toy(tmp_path, "  toy_count: {n: 3}\n")
    pipe = load_pipeline(str(path), root=str(tmp_path / "runs"))
    run_pipeline(pipe, quiet=True)
    run = cached_run(pipe, "toy_count")
    save_json(run.path / "big.json", {"x": list(range(100))})  # not in the manifest: never exported
    dest = tmp_path / "r" / "toy_count" / run.path.name
    changed, size, left = export_run(run, dest, max_bytes=1)
    assert changed and size == 0 and left == 1 and not (dest / "big.json").exists()
    assert "weights or arrays" in load_json(dest / RECEIPT)["omitted"]["counts.npz"]
    export_run(run, dest, max_bytes=10**6)
    assert load_json(dest / RECEIPT)["included"] == []  # counts.npz is an array whatever its size


def _run_export_wipe(tmp_path, cli_env, body):
    path = toy(tmp_path, body)
    assert synth("run", "all", "-p", str(path), "-q", env=cli_env).returncode == 0
    keys = {n["node"]: n["key"] for n in json.loads(synth("status", "-p", str(path), "--json", env=cli_env).stdout)["nodes"]}
    out = tmp_path / "receipts"
    assert synth("receipts", "export", "-p", str(path), "--out", str(out), env=cli_env).returncode == 0
    original = tmp_path / "runs.orig"
    shutil.move(tmp_path / "runs", original)
    return path, keys, out, original


def test_receipts_stand_for_runs_and_what_needs_weights_is_recomputed_equal(tmp_path, cli_env):
    path, keys, out, original = _run_export_wipe(tmp_path, cli_env, "  toy_count: {n: 5}\n  toy_scale: {factor: 3}\n")
    env = dict(cli_env)
    status = json.loads(synth("status", "-p", str(path), "--receipts", str(out), "--json", env=env).stdout)
    assert {n["node"]: n["state"] for n in status["nodes"]} == {"toy_count": "receipt", "toy_scale": "receipt"}
    # everything has a receipt: a fresh root runs nothing
    r = synth("run", "all", "-p", str(path), "--receipts", str(out), env=env)
    assert r.returncode == 0 and not (tmp_path / "runs" / "toy_count").exists(), r.stderr
    # toy_scale's receipt gone (the campaign ended before it): toy_scale reads counts.npz, which the
    # receipt of toy_count lacks: toy_count is recomputed under its key and checked against its receipt
    shutil.rmtree(out / "toy_scale")
    plan = synth("run", "all", "-p", str(path), "--receipts", str(out), "--dry-run", env=env).stdout
    assert "its receipt lacks counts.npz, which toy_scale reads" in plan, plan
    r = synth("run", "all", "-p", str(path), "--receipts", str(out), "-j", "2", env=env)
    assert r.returncode == 0, r.stderr
    (count,) = manifests(tmp_path / "runs", "toy_count")
    assert count["key"] == keys["toy_count"] and count["receipt_check"]["equal"] is True
    assert count["receipt_check"]["checked"] == 1
    (scale,) = manifests(tmp_path / "runs", "toy_scale")
    (before,) = manifests(original, "toy_scale")
    assert scale["key"] == before["key"] and scale["files"] == before["files"]
    # exported again: toy_count's receipt keeps the first run's manifest (its machine and time) and
    # lists the equal recomputation; a third export changes nothing
    (mpath,) = (out / "toy_count").glob(f"*/{MANIFEST}")
    first = mpath.read_bytes()
    assert count["finished"] != load_json(mpath)["finished"] or count["started"] != load_json(mpath)["started"]
    export = ("receipts", "export", "-p", str(path), "--receipts", str(out), "--out", str(out))
    r = synth(*export, env=env)
    assert r.returncode == 0 and "(2 written, 0 unchanged)" in r.stdout, r.stdout
    assert mpath.read_bytes() == first
    assert load_json(mpath.parent / RECEIPT)["recomputed"] == [
        {"finished": count["finished"], "cpu_model": count["numerics"]["cpu_model"],
         "cpu_vendor": count["numerics"]["cpu_vendor"], "checked": 1, "equal": True}]
    assert load_json(out / "index.json")["nodes"]["toy_count"]["finished"] == load_json(mpath)["finished"]
    r = synth(*export, env=env)
    assert r.returncode == 0 and "(0 written, 2 unchanged)" in r.stdout, r.stdout


def test_an_export_from_a_fresh_root_keeps_the_receipts_already_in_its_folder(tmp_path, cli_env):
    """A fresh machine's export (an empty runs root, no --receipts) into the committed folder: the receipts
    there stand for their runs, so the index still lists every node and none is called stale or unfinished."""
    path, keys, out, _ = _run_export_wipe(tmp_path, cli_env, "  toy_count: {n: 5}\n  toy_scale: {factor: 3}\n")
    before = load_json(out / "index.json")["nodes"]
    r = synth("receipts", "export", "-p", str(path), "--out", str(out), env=cli_env)
    assert r.returncode == 0, r.stderr
    assert "2 of 2 nodes (0 written, 2 unchanged)" in r.stdout and "stale" not in r.stdout, r.stdout
    assert "not finished" not in r.stdout and "no node has now" not in r.stdout, r.stdout
    index = load_json(out / "index.json")
    assert {name: node["key"] for name, node in index["nodes"].items()} == keys and index["missing"] == []
    assert {name: node["metrics"] for name, node in index["nodes"].items()} == {
        name: node["metrics"] for name, node in before.items()}


def test_a_whole_stages_receipts_carry_its_weights_and_nothing_upstream_is_recomputed(tmp_path, cli_env):
    """``--whole toy_count``: its receipt holds counts.npz too, so on a fresh root toy_scale (which reads it)
    runs on the receipt alone; a stage name that is not the pipeline's is one line."""
    path = toy(tmp_path, "  toy_count: {n: 5}\n  toy_scale: {factor: 3}\n")
    assert synth("run", "all", "-p", str(path), "-q", env=cli_env).returncode == 0
    out = tmp_path / "receipts"
    bad = synth("receipts", "export", "-p", str(path), "--out", str(out), "--whole", "toy_cont", env=cli_env)
    assert bad.returncode == 2 and "--whole names a stage" in bad.stderr and "toy_count" in bad.stderr, bad.stderr
    r = synth("receipts", "export", "-p", str(path), "--out", str(out), "--whole", "toy_count", env=cli_env)
    assert r.returncode == 0 and "1 files left out" in r.stdout, r.stdout  # toy_scale's array only
    (dest,) = (out / "toy_count").iterdir()
    assert load_json(dest / RECEIPT)["included"] == ["counts.npz"] and (dest / "counts.npz").is_file()
    shutil.rmtree(out / "toy_scale")
    shutil.move(tmp_path / "runs", tmp_path / "runs.orig")
    plan = synth("run", "all", "-p", str(path), "--receipts", str(out), "--dry-run", env=cli_env).stdout
    assert "would run" in plan and "toy_scale" in plan and "lacks" not in plan, plan
    assert synth("run", "all", "-p", str(path), "--receipts", str(out), "-q", env=cli_env).returncode == 0
    assert not manifests(tmp_path / "runs", "toy_count") and len(manifests(tmp_path / "runs", "toy_scale")) == 1
    (scale,), (before,) = manifests(tmp_path / "runs", "toy_scale"), manifests(tmp_path / "runs.orig", "toy_scale")
    assert scale["key"] == before["key"] and scale["files"] == before["files"]


def test_a_recomputed_run_that_differs_from_its_receipt_is_said_loudly(tmp_path, cli_env):
    path, keys, out, _ = _run_export_wipe(tmp_path, cli_env, "  toy_count: {n: 5}\n  toy_scale: {factor: 3}\n")
    shutil.rmtree(out / "toy_scale")
    # the receipt of another machine that made other bytes under the same key (resealed: it still vouches)
    (mpath,) = (out / "toy_count").glob(f"*/{MANIFEST}")
    m = load_json(mpath)
    m["files"][0]["sha256"] = "0" * 64
    m["seal"] = manifest_seal(m)
    save_json(mpath, m)
    r = synth("run", "all", "-p", str(path), "--receipts", str(out), "-q", env=cli_env)
    assert r.returncode == 1, r.stderr
    assert "RECOMPUTED RUNS DIFFER FROM THEIR RECEIPTS" in r.stderr and "counts.npz" in r.stderr, r.stderr
    (count,) = manifests(tmp_path / "runs", "toy_count")
    assert count["receipt_check"] == {"receipt": m["key"], "equal": False, "checked": 1, "differing": ["counts.npz"]}
    status = synth("status", "-p", str(path), "--receipts", str(out), env=cli_env).stdout
    assert "DIFFERS from it: counts.npz" in status, status


def test_clean_never_touches_receipts(tmp_path, cli_env):
    path, _, out, _ = _run_export_wipe(tmp_path, cli_env, "  toy_count: {n: 5}\n")
    before = sorted(p.relative_to(out).as_posix() for p in out.rglob("*"))
    r = synth("clean", "-p", str(path), "--all", "--receipts", str(out), env=cli_env)
    assert r.returncode == 0 and sorted(p.relative_to(out).as_posix() for p in out.rglob("*")) == before


@pytest.mark.slow
def test_tiny_chain_wiped_and_resumed_from_receipts_has_the_same_keys_and_numbers(tmp_path):
    """Run tiny, export its receipts, wipe the runs root: the report from the receipts alone, and the
    campaign resumed on a fresh root (the receipts of finetune and evaluate gone: the chain up to them
    recomputed, each checked against its receipt), give the same keys and the same report numbers."""
    env = {**__import__("os").environ, "SYNTH_RUNS": str(tmp_path / "runs")}
    p = str(TINY)
    assert synth("run", "all", "-p", p, "-q", env=env).returncode == 0
    assert synth("report", "-p", p, "--out", str(tmp_path / "ref"), "-q", env=env).returncode == 0
    r = synth("receipts", "export", "-p", p, "--out", str(tmp_path / "receipts"), env=env)
    assert r.returncode == 0 and "12 of 12 nodes" in r.stdout, r.stdout + r.stderr
    shutil.rmtree(tmp_path / "runs")
    receipts = tmp_path / "receipts"
    assert not list(receipts.rglob("*.pt")) and not list(receipts.rglob("*.zip")) and not list(receipts.rglob("*.npz"))

    r = synth("report", "-p", p, "--receipts", str(receipts), "--out", str(tmp_path / "from_receipts"),
              "--compare", str(tmp_path / "ref" / "tiny"), env=env)
    assert r.returncode == 0 and "reproduced: all" in r.stdout and "run keys: all 12 equal" in r.stdout, r.stdout + r.stderr
    about = (tmp_path / "from_receipts" / "tiny" / "REPORT.md").read_text()
    assert f"from the receipts in `{receipts}` (12 of 12 runs: manifests and small outputs)." in about
    assert "cached runs under" not in about  # the wiped root gave none

    pipe = load_pipeline(p, root=str(tmp_path / "runs"), receipts=str(receipts))
    for node in ("finetune", "evaluate"):
        shutil.rmtree(receipts / pipe.nodes[node].spec.name / pipe.key(node)[:16])
    r = synth("run", "all", "-p", p, "--receipts", str(receipts), "-q", env=env)
    assert r.returncode == 0, r.stderr
    store = Store(tmp_path / "runs")
    recomputed = {run.manifest["node"]: run.manifest.get("receipt_check") for run in store.runs()}
    assert set(recomputed) == {"teacher", "rollouts", "saliency", "regimes", "distill", "finetune", "evaluate"}
    for node, check in recomputed.items():
        if node not in ("finetune", "evaluate"):
            assert check["equal"] and check["checked"] >= 1, (node, check)
    r = synth("report", "-p", p, "--receipts", str(receipts), "--out", str(tmp_path / "resumed"),
              "--compare", str(tmp_path / "ref" / "tiny"), env=env)
    assert r.returncode == 0 and "reproduced: all" in r.stdout and "run keys: all 12 equal" in r.stdout, r.stdout + r.stderr
    about = (tmp_path / "resumed" / "tiny" / "REPORT.md").read_text()
    assert (f"from the cached runs under `{tmp_path / 'runs'}` (7 of 12 runs) and the receipts in `{receipts}` "
            "(5 of 12 runs: manifests and small outputs).") in about
