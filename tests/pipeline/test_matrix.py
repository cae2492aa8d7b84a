"""Sweeps as data: `matrix:` nodes expand into their grid; inputs follow shared axes."""

from pathlib import Path

import pytest

from synth.errors import ConfigError
from synth.pipeline.runner import load_pipeline, run_pipeline

DATA = Path(__file__).parent / "data"
GRID = """\
seed: 0
stages:
  toy_count: {n: 3}
  count: {stage: toy_count, matrix: {seed: [0, 1], n: [2, 4]}}
  scale: {stage: toy_scale, matrix: {seed: [0, 1], n: [2, 4]}, inputs: {toy_count: count}, factor: 3}
  scale_shared: {stage: toy_scale, name: "shared_x{factor}", matrix: {factor: [1, 2]}}
"""


def _pipe(tmp_path, text, overrides=()):
    path = tmp_path / "grid.yaml"
    path.write_text(text)
    return load_pipeline(str(path), list(overrides), root=str(tmp_path / "runs"))


def test_matrix_expands_names_configs_and_follows_shared_axes(tmp_path):
    pipe = _pipe(tmp_path, GRID, ["scale_n4_*.factor=5"])
    assert list(pipe.nodes) == ["toy_count", "count_n2_s0", "count_n2_s1", "count_n4_s0", "count_n4_s1",
                                "scale_n2_s0", "scale_n2_s1", "scale_n4_s0", "scale_n4_s1", "shared_x1", "shared_x2"]
    assert pipe.nodes["count_n4_s1"].config_dict == {"n": 4, "sleep": 0.0, "seed": 1}
    assert pipe.nodes["scale_n4_s1"].inputs == {"toy_count": "count_n4_s1"}
    assert pipe.nodes["shared_x2"].inputs == {"toy_count": "toy_count"}  # no axis in common: shared
    assert [pipe.nodes[n].config.factor for n in ("scale_n2_s0", "scale_n4_s0", "scale_n4_s1")] == [3, 5, 5]
    assert pipe.axes["scale_n2_s1"] == {"n": 2, "seed": 1} and "toy_count" not in pipe.axes
    runs = run_pipeline(pipe, ["scale_n4_s1"], quiet=True)
    assert runs["scale_n4_s1"].metrics["total"] == 5 * (0 + 1 + 2 + 3)


@pytest.mark.parametrize("text, message", [
    ("  bad: {stage: toy_count, matrix: {nn: [1, 2]}}\n",
     r"^bad.matrix: bad axis `nn`: neither a config field of its stage nor an axis of a matrix input. Did you mean: `n`\?"),
    ("  bad: {stage: toy_count, matrix: {n: 3}}\n", r"^bad.matrix.n: expected a non-empty list of values, got 3$"),
    ("  toy_count_n1: {stage: toy_count}\n  toy_count: {matrix: {n: [1, 2]}}\n",
     r"^toy_count: expanded name `toy_count_n1` clashes with another node of grid; give the matrix a `name:` template$"),
    ("  c: {stage: toy_count, matrix: {n: [1, 2]}}\n  s: {stage: toy_scale, inputs: {toy_count: c}}\n",
     r"^s.inputs.toy_count: `c` is a matrix over n; read one of its nodes \(c_n1, c_n2, ...\) or give s the same matrix$"),
    ("  c: {stage: toy_count, matrix: {n: [1, 2], seed: [0, 1]}}\n  s: {stage: toy_scale, matrix: {n: [1]}, inputs: {toy_count: c}}\n",
     r"^s.inputs.toy_count: `c` is a matrix over seed, which s is not; add seed to its matrix$"),
    ("  c: {stage: toy_count, name: 'c{m}', matrix: {n: [1, 2]}}\n", r"^c.name: template 'c\{m\}' names no axis 'm'; axes: n$"),
    ("  c: {stage: toy_count, n: 2, matrix: {n: [1, 2]}}\n", r"^c: `n` is both a matrix axis and a value; keep one$"),
])
def test_bad_matrix_is_one_clear_line(tmp_path, text, message):
    with pytest.raises(ConfigError, match=message):
        _pipe(tmp_path, "stages:\n" + text)


def test_set_on_a_matrix_node_sets_each_of_its_nodes(tmp_path):
    pipe = _pipe(tmp_path, GRID, ["scale.factor=7"])
    assert {pipe.nodes[n].config.factor for n in pipe.matrices["scale"].nodes.values()} == {7}
    assert {pipe.nodes[n].config.factor for n in ("shared_x1", "shared_x2")} == {1, 2}
    with pytest.raises(ConfigError, match=r"^--set count.n: `n` is an axis of matrix count; set one node \(count_n2_s0.n=...\)"):
        _pipe(tmp_path, GRID, ["count.n=5"])


def test_status_groups_expanded_nodes_by_matrix(tmp_path, capsys):
    from synth.cli import main

    (tmp_path / "grid.yaml").write_text(GRID)
    assert main(["status", "-p", str(tmp_path / "grid.yaml"), "--root", str(tmp_path / "runs")]) == 0
    out = capsys.readouterr().out
    assert "count  matrix n=[2, 4] x seed=[0, 1]: 4 nodes, 0 cached" in out
    assert "  n=4 seed=1" in out and "count_n4_s1" in out


def test_keycorridor_matrix_file_keys_equal_the_hand_written_file():
    old = load_pipeline(str(DATA / "keycorridor_handwritten.yaml"), root="/nonexistent")
    new = load_pipeline("keycorridor", root="/nonexistent")
    seeded = {n.removesuffix("_s0") for n in new.nodes if n.endswith("_s0")}
    renamed = {o: (f"{o}_s0" if o in seeded else o) for o in old.nodes}
    extra = sorted(set(new.nodes) - set(renamed.values()))  # seeds the hand-written file did not have
    assert extra == sorted(f"{row}_s{seed}" for row in ("finetune_weak", "finetune_weak_mono_std", "evaluate_weak",
                                                        "evaluate_weak_mono_std") for seed in (3, 4, 5))
    assert set(renamed.values()) <= set(new.nodes)
    for o, n in renamed.items():
        assert new.nodes[n].config_dict == old.nodes[o].config_dict, n
        assert new.nodes[n].inputs == {s: renamed[src] for s, src in old.nodes[o].inputs.items()}, n
        assert new.key(n) == old.key(o), n
    assert sum(1 for line in (Path(__file__).parents[2] / "pipelines" / "keycorridor.yaml").open()) < 112  # 250 by hand


def test_run_targets_a_matrix_by_its_name_or_nodes_by_a_glob(tmp_path, capsys):
    from synth.cli import main
    from synth.errors import StageError

    pipe = _pipe(tmp_path, GRID)
    assert pipe.targets(["count"]) == ["count_n2_s0", "count_n2_s1", "count_n4_s0", "count_n4_s1"]
    assert pipe.targets(["scale_*_s1", "scale_n2_s1", "toy_count"]) == ["scale_n2_s1", "scale_n4_s1", "toy_count"]
    with pytest.raises(StageError, match=r"^pipeline grid: the pattern `nope\*` matches no stage$"):
        pipe.targets(["nope*"])
    with pytest.raises(StageError, match=r"^pipeline grid has no stage `scal`"):
        pipe.targets(["scal"])
    (tmp_path / "grid.yaml").write_text(GRID)
    assert main(["run", "scale_shared", "-p", str(tmp_path / "grid.yaml"), "--root", str(tmp_path / "runs"), "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert "would run  shared_x1" in out and "would run  shared_x2" in out and "count_n2_s0" not in out


@pytest.mark.parametrize("name", ["hardrouting-minigrid", "hardrouting-minigrid-return"])
def test_pipelines_built_on_the_quick_chain_share_its_keys(name):
    """Their descriptions say they reuse pipelines/quick.yaml's synthesis route with the same keys; a change
    to quick's chain (its teacher's seed) must reach them, or they train on another teacher than they say."""
    quick = load_pipeline("quick", root="/nonexistent")
    pipe = load_pipeline(name, root="/nonexistent")
    for node in ("teacher", "rollouts", "saliency", "regimes", "distill"):
        assert pipe.key(node) == quick.key(node), f"{name}: {node}"
