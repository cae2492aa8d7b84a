"""Code-aware keys: a stage's module and what it imports are part of its runs' keys."""

import subprocess
import sys
import textwrap

import pytest

from synth.pipeline import code
from synth.pipeline.runner import load_pipeline, pipeline_status, run_pipeline

STAGE = '''\
"""A stage whose maths lives in another module of its package."""
from dataclasses import dataclass

from synth.artifacts import save_json
from synth.pipeline.registry import stage
from codepkg.core import double


@dataclass(frozen=True)
class EditConfig:
    n: int = 3
    """Input."""


@stage("toy_edit", config=EditConfig, headline="value")
def run(ctx):
    """Double n."""
    save_json(ctx.out / "value.json", {"value": double(ctx.config.n)})
    return {"value": double(ctx.config.n)}
'''

CORE = '''\
"""Maths of the toy stage."""


def double(x):
    """Twice x."""
    return 2 * x
'''

PIPELINE = "stages:\n  toy_edit: {n: 3}\n  toy_count: {n: 2}\n"


@pytest.fixture
def codepkg(tmp_path, monkeypatch):
    """A package ``codepkg`` (stage.py importing core.py) on sys.path, its stage registered."""
    pkg = tmp_path / "mods" / "codepkg"
    pkg.mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "stage.py").write_text(STAGE)
    (pkg / "core.py").write_text(CORE)
    monkeypatch.syspath_prepend(str(tmp_path / "mods"))
    import importlib

    importlib.import_module("codepkg.stage")
    code.clear_cache()
    yield pkg
    code.clear_cache()
    for name in [m for m in sys.modules if m.startswith("codepkg")]:
        del sys.modules[name]


def _edit(path, text):
    path.write_text(text)
    code.clear_cache()


def test_normalised_source_ignores_comments_docstrings_and_formatting():
    base = code.source_hash(CORE)
    assert code.source_hash(CORE.replace('"""Twice x."""', '"""Two times x, documented better."""')) == base
    assert code.source_hash(CORE.replace("return 2 * x", "return (2 *\n            x)  # why")) == base
    assert code.source_hash(CORE.replace('"""Maths of the toy stage."""\n', "")) == base
    assert code.source_hash(CORE.replace("2 * x", "3 * x")) != base
    assert code.source_hash(CORE.replace("x):", "y):").replace("* x", "* y")) != base


def test_report_hooks_of_a_stage_module_do_not_count():
    base = code.source_hash(STAGE)
    hook = ('\n\n@report_section("toy_edit")\ndef section(ctx):\n    return ["## toy"]\n'
            '\n\n@registry.summary("toy_edit")\ndef text(run):\n    return "toy"\n')
    assert code.source_hash(STAGE + hook) == base
    assert code.source_hash(STAGE + hook.replace("report_section", "stage")) != base  # any other function counts


def test_code_set_follows_imports_and_leaves_out_the_runner():
    finetune = code.code_hashes(["synth.finetune.stage"])
    assert {"synth/finetune/stage.py", "synth/ppo/core.py", "synth/graph/executor.py"} <= set(finetune)
    assert not [p for p in finetune if p.startswith(("synth/pipeline/", "synth/report/")) or p.endswith("/report.py")]
    loaded = code.code_hashes(["synth.teacher.loading"])
    assert "synth/teacher/loading.py" in loaded and "synth/teacher/training.py" not in loaded
    assert "synth/teacher/training.py" in code.code_hashes(["synth.teacher.stage"])
    rollouts = code.code_hashes(["synth.teacher.rollouts"])  # rolling a teacher out runs no PPO training code
    assert {"synth/teacher/rollouts.py", "synth/teacher/core.py"} <= set(rollouts)
    assert "synth/teacher/training.py" not in rollouts and "synth/teacher/stage.py" not in rollouts


def test_code_edit_marks_runs_stale_with_the_module(codepkg, tmp_path):
    yaml_path = tmp_path / "p.yaml"
    yaml_path.write_text(PIPELINE)
    pipe = load_pipeline(str(yaml_path), root=str(tmp_path / "runs"))
    runs = run_pipeline(pipe, quiet=True)
    assert runs["toy_edit"].manifest["code"]["codepkg/core.py"] == code.source_hash(CORE)
    count_key = pipe.key("toy_count")

    _edit(codepkg / "core.py", CORE.replace('"""Twice x."""', '"""Twice x (doc edit)."""')
          .replace("return 2 * x", "return (2 *\n            x)  # a comment"))
    same = load_pipeline(str(yaml_path), root=str(tmp_path / "runs"))
    assert same.key("toy_edit") == pipe.key("toy_edit")
    assert {r.node: r.state for r in pipeline_status(same)} == {"toy_edit": "cached", "toy_count": "cached"}

    _edit(codepkg / "core.py", CORE.replace("2 * x", "3 * x"))
    edited = load_pipeline(str(yaml_path), root=str(tmp_path / "runs"))
    rows = {r.node: r for r in pipeline_status(edited)}
    assert rows["toy_edit"].state == "stale" and rows["toy_edit"].detail == "code changed: codepkg/core.py"
    assert rows["toy_count"].state == "cached" and edited.key("toy_count") == count_key
    assert edited.key("toy_edit") != pipe.key("toy_edit")


def test_loaded_teacher_depends_on_loading_code_only():
    from synth.pipeline.registry import get_stage
    from synth.teacher.config import TeacherConfig

    spec = get_stage("teacher")
    assert spec.code_modules(TeacherConfig(load="zoo/x.zip")) == ("synth.teacher.loading",)
    assert spec.code_modules(TeacherConfig()) == ("synth.teacher.stage",)


def test_status_names_the_changed_module_through_the_cli(tmp_path, cli_env):
    mods = tmp_path / "mods" / "codepkg"
    mods.mkdir(parents=True)
    (mods / "__init__.py").write_text("")
    (mods / "stage.py").write_text(STAGE)
    (mods / "core.py").write_text(CORE)
    (tmp_path / "p.yaml").write_text("stages:\n  toy_edit: {n: 3}\n")
    env = {**cli_env, "PYTHONPATH": f"{tmp_path / 'mods'}:{cli_env['PYTHONPATH']}", "SYNTH_STAGE_MODULES": "codepkg.stage"}
    synth = lambda *a: subprocess.run([sys.executable, "-m", "synth.cli", *a, "-p", str(tmp_path / "p.yaml")],  # noqa: E731
                                      env=env, capture_output=True, text=True, timeout=120)
    assert synth("--quiet", "run").returncode == 0
    (mods / "core.py").write_text(textwrap.dedent(CORE).replace("2 * x", "x + x + 1"))
    out = synth("status")
    assert out.returncode == 0, out.stderr
    assert "stale" in out.stdout and "code changed: codepkg/core.py" in out.stdout
