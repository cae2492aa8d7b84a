"""Numerics profiles: keyed, applied, checked and recorded (synth/numerics.py)."""

import os
import subprocess
import sys

import pytest

from synth import numerics
from synth.errors import ConfigError
from synth.pipeline.runner import load_pipeline
from synth.pipeline.store import compute_key

from tests.conftest import TINY


def test_the_profile_is_part_of_the_key(tmp_path):
    avx2 = load_pipeline(str(TINY), root=str(tmp_path))
    baseline = load_pipeline(str(TINY), root=str(tmp_path), numerics="baseline")
    assert avx2.numerics.name == "avx2" and baseline.numerics.name == "baseline"
    assert avx2.key("teacher") != baseline.key("teacher")
    assert avx2.key("teacher") == load_pipeline(str(TINY), root=str(tmp_path), numerics="avx2").key("teacher")
    # the profile's settings, not only its name, make the key
    payload = numerics.PROFILES["avx2"].key_payload()
    other = {**payload, "threads": 2}
    assert compute_key("s", "1", {}, {}, numerics=payload) != compute_key("s", "1", {}, {}, numerics=other)


def test_an_unknown_profile_is_one_line_with_the_choices():
    with pytest.raises(ConfigError, match=r"unknown numerics profile `avx3`\. Did you mean: `avx2`\?.*Profiles: avx2, baseline, native"):
        numerics.get_profile("avx3")


def test_apply_sets_every_variable_and_the_check_sees_a_changed_one(monkeypatch):
    profile = numerics.get_profile("avx2")
    for var, value in profile.environment().items():
        assert os.environ.get(var) == value  # the suite runs under the default profile (tests/conftest.py)
    seen = numerics.check(profile)
    assert seen["aten_capability"] == "AVX2" and seen["openblas_coretype"] == "Haswell"
    assert seen["MKL_CBWR"] == "AVX2,STRICT" and seen["NPY_DISABLE_CPU_FEATURES"] == numerics.NPY_AVX512
    assert seen["mkl_branch"] == "AVX2"  # granted on any vendor's CPU (the shim where it is not Intel's)
    assert seen["OMP_NUM_THREADS"] == "1" and seen["deterministic"] is True
    monkeypatch.setenv("ONEDNN_MAX_CPU_ISA", "AVX512_CORE")
    with pytest.raises(ConfigError, match=r"not under numerics profile avx2: ONEDNN_MAX_CPU_ISA='AVX512_CORE' \(profile: 'AVX2'\)"):
        numerics.check(profile)


def test_every_adam_synth_builds_takes_the_fused_step():
    """Adam's per-tensor and foreach steps call torch.sqrt (MKL's VML), which rounds otherwise on AMD than on
    Intel CPUs; only the fused step is vendor-neutral. So synth builds its Adams through numerics.adam alone
    (the teacher's SB3 Adam through policy_kwargs), and no module constructs torch.optim.Adam itself."""
    import re
    from pathlib import Path

    import torch

    from synth.teacher.core import policy_kwargs

    root = Path(numerics.__file__).parent
    built = [f"{path.relative_to(root)}:{n}" for path in sorted(root.rglob("*.py")) if path.name != "numerics.py"
             for n, line in enumerate(path.read_text().splitlines(), 1) if re.search(r"\bAdam\(", line)]
    assert built == [], f"torch.optim.Adam built outside numerics.adam: {built}"
    opt = numerics.adam([torch.nn.Parameter(torch.ones(3))], lr=0.1, eps=1e-5)
    assert [(g["fused"], g["foreach"], g["eps"], g["lr"]) for g in opt.param_groups] == [(True, None, 1e-5, 0.1)]
    assert policy_kwargs("cnn")["optimizer_kwargs"] == {"eps": 1e-5, "fused": True}


def test_a_process_that_loaded_torch_under_another_path_is_refused():
    """torch imported (and a kernel run) before the profile: the stage would compute on the wrong path."""
    script = ("import os; os.environ['ATEN_CPU_CAPABILITY'] = 'default'\n"
              "import torch; torch.ones(8).exp()\n"
              "from synth import numerics; p = numerics.apply('avx2')\n"
              "try:\n    numerics.check(p)\nexcept Exception as exc:\n    print(exc)\n")
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=600,
                         env={k: v for k, v in os.environ.items() if k != "ATEN_CPU_CAPABILITY"})
    assert "torch dispatches DEFAULT kernels (profile: avx2)" in out.stdout, out.stdout + out.stderr


def test_the_manifest_records_the_profile_and_the_machine(tiny_runs):
    _, runs = tiny_runs
    record = runs["teacher"].manifest["numerics"]
    assert record["profile"] == "avx2"
    assert record["settings"] == numerics.PROFILES["avx2"].key_payload()
    assert record["observed"]["aten_capability"] == "AVX2"
    assert record["observed"]["torch_threads"] == 1
    assert record["observed"]["mkl_branch"] == "AVX2"  # granted in the stage's own process too (the shim inherited)
    assert "avx2" in record["isa"] and record["cpu_model"]
    assert record["builds"]["torch"].startswith("2.") and record["builds"]["onednn"].startswith("v")


def test_the_cli_refuses_an_unknown_profile_in_one_line(tmp_path):
    out = subprocess.run([sys.executable, "-m", "synth.cli", "--numerics", "fast", "status", "-p", str(TINY),
                          "--root", str(tmp_path)], capture_output=True, text=True, timeout=600)
    assert out.returncode == 2
    assert out.stderr.strip().splitlines() == [
        "synth: error: unknown numerics profile `fast`. Profiles: avx2, baseline, native"]


def _synth(root, *args, env_extra=None, emulator=()):
    env = {k: v for k, v in os.environ.items() if k not in numerics.PROFILES["avx2"].environment()
           and k != numerics.PROFILE_VAR}
    env.update(env_extra or {})
    out = subprocess.run([*emulator, sys.executable, "-m", "synth.cli", "--quiet", *args, "-p", str(TINY), "--root",
                          str(root)], capture_output=True, text=True, env=env, timeout=1800)
    assert out.returncode == 0, out.stderr
    return out


def _file_tables(root) -> dict[str, dict[str, str]]:
    """``{stage/key: {path: sha256}}`` of every finished run under a runs root."""
    import json

    tables = {}
    for manifest in sorted(root.glob("*/*/manifest.json")):
        m = json.loads(manifest.read_text())
        tables[f"{m['stage']}/{m['key'][:12]}"] = {f["path"]: f["sha256"] for f in m["files"]}
    return tables


@pytest.mark.slow
def test_the_tiny_chain_gives_the_same_bytes_whatever_code_path_the_machine_would_pick(tmp_path):
    """The CI check of "one key, one result": the tiny chain (teacher to fine-tuning) run plainly, and
    run again in an environment that asks every library for other code paths (a machine whose
    libraries pick other kernels), gives the same keys and byte-identical artifacts under the profile;
    under another profile the same chain has other keys and other weights."""
    other_paths = {"ATEN_CPU_CAPABILITY": "default", "ONEDNN_MAX_CPU_ISA": "SSE41", "MKL_CBWR": "COMPATIBLE",
                   "OPENBLAS_CORETYPE": "Nehalem", "OMP_NUM_THREADS": "2"}
    _synth(tmp_path / "plain", "run", "finetune")
    _synth(tmp_path / "forced", "run", "finetune", env_extra=other_paths)
    plain, forced = _file_tables(tmp_path / "plain"), _file_tables(tmp_path / "forced")
    assert sorted(plain) == sorted(forced) and len(plain) == 6
    for run, files in plain.items():
        assert files == forced[run], run
    _synth(tmp_path / "baseline", "--numerics", "baseline", "run", "teacher")
    (baseline_run, baseline_files), = _file_tables(tmp_path / "baseline").items()
    teacher_run = next(r for r in plain if r.startswith("teacher/"))
    assert baseline_run != teacher_run
    assert baseline_files["teacher.zip"] != plain[teacher_run]["teacher.zip"]


@pytest.mark.slow
def test_the_tiny_chain_gives_the_same_bytes_on_an_emulated_intel_cpu(tmp_path):
    """One key, one result across CPU vendors: the tiny chain (teacher to fine-tuning) run on this machine
    and again under ``qemu-x86_64 -cpu Haswell`` (Debian's qemu-user: an emulated CPU whose CPUID says
    GenuineIntel, AVX2 and no AVX-512, so MKL takes its Intel branches and numpy its AVX2 loops) gives
    byte-identical artifacts. Under the profile's former MKL branch (AVX2,STRICT, which MKL honours on
    Intel CPUs only) the tiny teacher alone differed between an AMD EPYC and the emulated CPU."""
    _synth(tmp_path / "here", "run", "finetune")
    _synth(tmp_path / "emulated", "run", "finetune", emulator=("qemu-x86_64", "-cpu", "Haswell"))
    here, emulated = _file_tables(tmp_path / "here"), _file_tables(tmp_path / "emulated")
    assert sorted(here) == sorted(emulated) and len(here) == 6
    for run, files in here.items():
        assert files == emulated[run], run


def test_the_mkl_shim_is_built_once_and_its_build_error_is_one_line(tmp_path, monkeypatch):
    monkeypatch.setenv("SYNTH_CACHE", str(tmp_path / "cache"))
    shim = numerics.mkl_shim_path()
    assert os.path.basename(shim).startswith("mkl-intel-shim-") and os.path.getsize(shim) > 0
    stamp = os.stat(shim).st_mtime_ns
    assert numerics.mkl_shim_path() == shim and os.stat(shim).st_mtime_ns == stamp
    monkeypatch.setenv("SYNTH_CACHE", str(tmp_path / "other"))
    monkeypatch.setenv("CC", str(tmp_path / "no-such-compiler"))
    with pytest.raises(ConfigError, match=r"could not build MKL's vendor shim .*needs a C compiler once") as err:
        numerics.mkl_shim_path()
    assert "\n" not in str(err.value)


def test_a_profile_without_the_shim_keeps_it_from_the_processes_it_starts(monkeypatch):
    """MKL told "Intel" under ``native`` would not be the library's own choice: apply() drops the shim from
    $LD_PRELOAD for children (keeping any other library there) and puts it back under the default."""
    monkeypatch.setenv("LD_PRELOAD", "/usr/lib/other.so")
    try:
        numerics.apply("native")
        assert os.environ["LD_PRELOAD"] == "/usr/lib/other.so"
        numerics.apply("avx2")
        preload = os.environ["LD_PRELOAD"].split(":")
        assert preload[-1] == "/usr/lib/other.so"
        if numerics.cpu_vendor() != "GenuineIntel":
            assert len(preload) == 2 and os.path.basename(preload[0]).startswith("mkl-intel-shim-")
    finally:
        numerics.apply("avx2")
