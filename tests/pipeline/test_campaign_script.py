"""scripts/campaign.sh: every campaign's phases name nodes or groups its pipeline has, with its overrides.

A phase that names no node stops the runner the moment the phase before it is done (hours into a
campaign, with nobody watching), so the names are checked here, against the pipelines as they are.
"""

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from synth import numerics
from synth.pipeline.runner import load_pipeline

SCRIPT = Path(__file__).parents[2] / "scripts" / "campaign.sh"


def entries() -> dict[str, str]:
    """name -> the body of the campaign's entry in the script's ``case`` block."""
    text = SCRIPT.read_text()
    block = text[text.index('case "$NAME" in'):text.index("esac")]
    return dict(re.findall(r"^  (\w+)\)\n(.*?);;", block, re.M | re.S))


def campaigns() -> dict[str, tuple[str, list[str], list[list[str]]]]:
    """name -> (pipeline, --set overrides, phases) read from the script's ``case`` block."""
    out = {}
    for name, body in entries().items():
        pipeline = re.search(r"PIPELINE=([\w.-]+)", body).group(1)
        sets = re.findall(r"--set '([^']+)'", body)
        phases = re.search(r"PHASES=\((.*)\)", body, re.S).group(1)
        out[name] = (pipeline, sets, [p.split() for p in re.findall(r'"([^"]*)"', phases)])
    return out


def test_the_script_defines_every_campaign():
    found = campaigns()
    assert set(found) == {"replication", "routing", "vizdoom"}
    assert all(phases and all(phases) for _, _, phases in found.values())


@pytest.mark.parametrize("name", ["replication", "routing", "vizdoom"])
def test_every_phase_names_nodes_of_its_pipeline(name, tmp_path):
    pipeline, sets, phases = campaigns()[name]
    pipe = load_pipeline(pipeline, sets, root=str(tmp_path))
    for phase in phases:
        assert pipe.targets(phase), phase  # raises ConfigError on a name the pipeline lacks


REPO = SCRIPT.parents[1]
#: Recomputes, with the code on PYTHONPATH, the key of every node a receipts index holds; prints the differing.
KEYS = """
import json, sys
from synth import numerics
numerics.apply()
from synth.pipeline.runner import load_pipeline
index = json.load(open(sys.argv[1]))
pipe = load_pipeline(index["pipeline"], list(index.get("overrides") or []), root=sys.argv[2])
print(json.dumps(sorted(n for n, rec in index["nodes"].items() if pipe.key(n) != rec["key"])))
"""


def campaign_commits() -> dict[str, str]:
    """name -> the commit its ``COMMIT=${CAMPAIGN_COMMIT:-...}`` default names."""
    text = SCRIPT.read_text()
    block = text[text.index('case "$NAME" in'):text.index("esac")]
    return dict(re.findall(r"^  (\w+)\)\n.*?COMMIT=\$\{CAMPAIGN_COMMIT:-([0-9a-f]+)\}", block, re.M | re.S))


def _keys_differing(commit: str, index: Path, tmp_path: Path) -> list[str]:
    """The nodes of a receipts ``index`` whose key ``commit``'s code (git archive into a temp dir) computes otherwise."""
    tree = tmp_path / "tree"
    tree.mkdir(parents=True)
    archive = subprocess.run(["git", "-C", str(REPO), "archive", commit, "synth", "pipelines", "zoo"],
                             capture_output=True, check=True).stdout
    subprocess.run(["tar", "-x", "-C", str(tree)], input=archive, check=True)
    env = {**os.environ, "PYTHONPATH": str(tree)}
    out = subprocess.run([sys.executable, "-c", KEYS, str(index), str(tmp_path / "runs")], capture_output=True,
                         text=True, env=env, cwd=tree, check=True).stdout
    return json.loads(out)


@pytest.mark.parametrize("name", ["replication", "routing", "vizdoom"])
def test_main_reaches_each_campaign_commit_and_its_code_keys_the_receipts(name, tmp_path):
    """A fresh clone of main has no tags and no side branches: the campaign's commit must be an ancestor
    of HEAD (the replication campaign's first 1.6 lived on a branch only and was lost), and its code must
    compute the keys its committed receipts carry, or the receipts stand for nothing a fresh machine runs.
    A campaign moved to a new commit starts with no receipts: its commit's code must then load its pipeline
    with the campaign's overrides."""
    commit = campaign_commits()[name]
    assert subprocess.run(["git", "-C", str(REPO), "merge-base", "--is-ancestor", commit, "HEAD"]).returncode == 0, \
        f"main does not reach campaign {name}'s commit {commit}"
    index = REPO / "receipts" / name / "index.json"
    if not index.exists():
        pipeline, sets, _ = campaigns()[name]
        index = tmp_path / "index.json"
        index.write_text(json.dumps({"pipeline": pipeline, "overrides": sets, "nodes": {}}))
        assert _keys_differing(commit, index, tmp_path) == []
        return
    assert _keys_differing(commit, index, tmp_path) == [], f"campaign {name}: commit {commit}'s code keys these receipts otherwise"
    assert len(json.loads(index.read_text())["nodes"]) > 0


def test_archived_receipts_keep_the_keys_of_the_commit_that_made_them(tmp_path):
    """receipts/archive/NAME-COMMIT holds a campaign's receipts from before it moved to another commit (the
    report made from them names that commit): that commit's code computes every one of their keys."""
    folders = sorted((REPO / "receipts" / "archive").glob("*-*"))
    assert folders, "receipts/archive holds the routing campaign's receipts of 40435a1"
    for folder in folders:
        commit = folder.name.rsplit("-", 1)[1]
        index = folder / "index.json"
        assert json.loads(index.read_text())["commit"].startswith(commit), folder
        assert _keys_differing(commit, index, tmp_path / folder.name) == [], folder


#: MKL's conditional-reproducibility branch for ``MKL_CBWR=AVX2,STRICT`` (the replication campaign's profile), read
#: from torch's linked-in MKL: ``MKL_CBWR_AVX2`` (10, mkl_cbwr.h) where MKL grants it; on an AMD CPU it reports
#: ``MKL_CBWR_AUTO`` (2) instead: its own dispatch.
BRANCH = """
import ctypes, os, torch
lib = ctypes.CDLL(os.path.join(os.path.dirname(torch.__file__), "lib", "libtorch_cpu.so"))
print(lib.mkl_serv_cbwr_get(1))
"""


def test_the_mkl_shim_preloaded_gets_the_avx2_branch_granted_on_any_vendor(tmp_path, monkeypatch):
    """The replication campaign's commit predates the shim: campaign.sh preloads main's (synth/mkl_intel_shim.c,
    built by numerics.mkl_shim_path) into its processes, and MKL grants them the AVX2 branch of their profile, so
    the campaign computes on an AMD CPU what it computes on an Intel one (docs/CAMPAIGNS.md)."""
    assert "VENDOR_BOUND=1" in entries()["replication"] and "VENDOR_BOUND" not in entries()["routing"]
    assert "numerics.load_mkl_shim()" in SCRIPT.read_text()
    monkeypatch.setenv("SYNTH_CACHE", str(tmp_path))
    shim = numerics.mkl_shim_path()
    assert shim.startswith(str(tmp_path)) and numerics.mkl_shim_path() == shim  # built once, then reused
    env = {**os.environ, "MKL_CBWR": "AVX2,STRICT", "LD_PRELOAD": shim}
    out = subprocess.run([sys.executable, "-c", BRANCH], env=env, capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["10"], out.stdout + out.stderr
