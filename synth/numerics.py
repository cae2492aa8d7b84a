"""Numerics profiles: one declared set of code paths, threads and determinism switches per process.

The same stage, config, inputs and code give the same bytes only if the floating-point kernels
that run are the same. On x86-64 five libraries choose their kernels from the CPU they find:

- ATen (torch's own vectorised ops: activations, reductions, Adam's foreach updates) dispatches
  to ``DEFAULT``, ``AVX2`` or ``AVX512`` builds of each kernel (``ATEN_CPU_CAPABILITY``);
- oneDNN (torch's convolutions on CPU) JIT-compiles ``avx2`` or ``avx512_core`` kernels whose
  blocking, and so whose order of summation, follows the vector width (``ONEDNN_MAX_CPU_ISA``);
- MKL (torch's GEMMs, every ``nn.Linear``, and its VML functions behind ``torch.sqrt``, ``exp`` and
  ``log`` on CPU) picks a code path by CPU vendor, ISA and thread count (``MKL_CBWR``, "conditional
  numerical reproducibility"; ``,STRICT``: whatever the arrays' alignment): it grants its ISA branches
  (``AVX2``, ``AVX512``) on Intel CPUs only and takes its own dispatch on other vendors' whatever the
  variable says, unless its vendor check is answered "Intel" (:func:`load_mkl_shim`: then an AMD CPU
  runs the Intel machine's AVX2 code); ``COMPATIBLE`` is one code path everywhere, at 2-3x the time
  of a small GEMM;
- OpenBLAS in numpy/scipy (PCA, least squares, K-means' distance GEMMs) picks a core type at
  load time (``OPENBLAS_CORETYPE``);
- numpy's own SIMD loops (float64 ``exp``/``log``, ``power``) take AVX-512 variants where the CPU has
  them (``NPY_DISABLE_CPU_FEATURES`` switches them off),

and all of them split reductions across however many threads the machine offers. A profile pins
each of these, so that a run keyed under it computes the same numbers on any x86-64 machine
whose CPU has the profile's ISA, whatever its vendor (the default's MKL branch by way of the shim:
``mkl_intel``). Two things are the code's part, not the
profile's: every Adam is ``fused=True`` (its CPU kernel takes the square root with the exact
vector instruction; the per-tensor and ``foreach`` steps call ``torch.sqrt``, i.e. MKL's VML, which
rounds otherwise on AMD than on Intel), and no training path calls ``torch.sqrt`` itself
(:func:`synth.ppo.core.stacked_ppo_terms` takes its norm-based form). ``tests/test_numerics.py``
checks the tiny chain's bytes under an emulated Intel CPU (``qemu-x86_64 -cpu Haswell``) against the
machine's own: MKL and numpy read the emulated CPUID (GenuineIntel, AVX2), and since qemu computes the
approximate instructions (``rcpps``, ``rsqrtps``) exactly where real CPUs of each vendor approximate
them their own way, equal bytes also say that none of those reaches a result. The profile's name and
settings are part of every cache key (:func:`synth.pipeline.store.compute_key`), and each manifest
records the profile with what the process actually ran (:func:`observed`) and the machine
(:func:`machine_info`).

The environment variables are read by the libraries lazily or at load: OpenBLAS when numpy is
first imported, the others at their first kernel call. :func:`apply` therefore runs first thing
in the ``synth`` command and in every worker process it spawns (the variables are inherited),
and :func:`check` verifies, before a stage runs, that this process really is under the profile.

>>> PROFILES["avx2"].env["ATEN_CPU_CAPABILITY"]
'avx2'
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass, field
from typing import Any

from synth.errors import ConfigError

#: Environment variable naming the profile of a process (set by ``synth --numerics``).
PROFILE_VAR = "SYNTH_NUMERICS"
#: The profile every run uses unless told otherwise.
DEFAULT_PROFILE = "avx2"

#: Keyword arguments of every ``torch.optim.Adam`` synth trains with (:func:`adam`; SB3's teacher takes them in its
#: ``optimizer_kwargs``): the fused step, whose square root rounds alike on every vendor's CPU (the docstring above).
ADAM_STEP: dict[str, Any] = {"fused": True}


def adam(params, lr: float, eps: float = 1e-8):
    """``torch.optim.Adam(params, lr, eps)`` on the fused step (:data:`ADAM_STEP`): the only Adam synth builds."""
    import torch  # not at import: this module is read before numpy and torch load (:func:`apply`)

    return torch.optim.Adam(params, lr=lr, eps=eps, **ADAM_STEP)


#: Thread-count variables pinned by every profile: OpenMP (torch, scikit-learn's K-means),
#: MKL and OpenBLAS. One thread makes every reduction's order independent of the machine's
#: core count; the stages' nets are tiny, and their torch threads are a config field anyway.
_THREAD_VARS = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")
#: numpy's dispatch groups above AVX2 (numpy 2.4's names), for ``NPY_DISABLE_CPU_FEATURES``
NPY_AVX512 = "X86_V4 AVX512_ICL AVX512_SPR"


@dataclass(frozen=True)
class NumericsProfile:
    """A named set of kernel choices, thread counts and determinism switches.

    Attributes:
        name: Its name in keys, manifests and ``--numerics``.
        description: One line for ``synth inspect`` and the report.
        env: Environment variables that select the libraries' code paths (empty values are
            removed from the environment: the library's own choice).
        threads: Threads of every pool (OpenMP, MKL, OpenBLAS); torch's intra-op count of a
            stage stays its config's ``torch_threads``.
        deterministic: ``torch.use_deterministic_algorithms`` for every stage.
        requires: CPU flags (``/proc/cpuinfo`` names) without which the profile cannot run.
        mkl_intel: On a CPU that is not Intel's, MKL's vendor check is answered "Intel" (:func:`load_mkl_shim`),
            so that it grants the ``MKL_CBWR`` branch the profile names there too.
    """

    name: str
    description: str
    env: dict[str, str] = field(default_factory=dict)
    threads: int = 1
    deterministic: bool = True
    requires: tuple[str, ...] = ()
    mkl_intel: bool = False

    def key_payload(self) -> dict[str, Any]:
        """What of the profile enters a cache key: everything that changes the numbers."""
        return {"name": self.name, "env": dict(sorted(self.env.items())), "threads": self.threads,
                "deterministic": self.deterministic, "mkl_intel": self.mkl_intel}

    def environment(self) -> dict[str, str | None]:
        """Every variable :func:`apply` sets (None: removed), thread counts included."""
        out: dict[str, str | None] = {k: (v or None) for k, v in self.env.items()}
        out.update({var: str(self.threads) for var in _THREAD_VARS})
        return out


PROFILES: dict[str, NumericsProfile] = {p.name: p for p in (
    NumericsProfile(
        "avx2",
        "AVX2 code paths on any vendor's CPU (ATen avx2, oneDNN AVX2, MKL CNR AVX2 strict with its vendor check "
        "answered Intel, OpenBLAS Haswell, numpy without AVX-512), one thread",
        {"ATEN_CPU_CAPABILITY": "avx2", "ONEDNN_MAX_CPU_ISA": "AVX2", "MKL_CBWR": "AVX2,STRICT",
         "OPENBLAS_CORETYPE": "Haswell", "NPY_DISABLE_CPU_FEATURES": NPY_AVX512},
        requires=("avx2", "fma"), mkl_intel=True,
    ),
    NumericsProfile(
        "baseline",
        "pre-AVX code paths (ATen default, oneDNN SSE4.1, MKL CNR compatible, OpenBLAS Nehalem, numpy SSE), one thread",
        {"ATEN_CPU_CAPABILITY": "default", "ONEDNN_MAX_CPU_ISA": "SSE41", "MKL_CBWR": "COMPATIBLE",
         "OPENBLAS_CORETYPE": "Nehalem", "NPY_DISABLE_CPU_FEATURES": f"X86_V3 {NPY_AVX512}"},
        requires=("sse4_1",),
    ),
    NumericsProfile(
        "native",
        "each library's own choice for this CPU (fastest; the same bytes only on the same kind of CPU), one thread",
        {"ATEN_CPU_CAPABILITY": "", "ONEDNN_MAX_CPU_ISA": "", "MKL_CBWR": "", "OPENBLAS_CORETYPE": "",
         "NPY_DISABLE_CPU_FEATURES": ""},
    ),
)}


def get_profile(name: str | None = None) -> NumericsProfile:
    """The profile called ``name`` (default: ``$SYNTH_NUMERICS``, else :data:`DEFAULT_PROFILE`).

    Raises:
        ConfigError: for an unknown name, with the valid ones.
    """
    from synth.errors import did_you_mean

    name = name or os.environ.get(PROFILE_VAR) or DEFAULT_PROFILE
    if name not in PROFILES:
        raise ConfigError(f"unknown numerics profile `{name}`.{did_you_mean(name, PROFILES)} "
                          f"Profiles: {', '.join(PROFILES)}")
    return PROFILES[name]


def _cpuinfo() -> dict[str, str]:
    """The first processor's fields of ``/proc/cpuinfo`` (empty where it cannot be read)."""
    fields: dict[str, str] = {}
    try:
        with open("/proc/cpuinfo") as handle:
            for line in handle:
                if not line.strip():
                    break
                name, _, value = line.partition(":")
                fields.setdefault(name.strip(), value.strip())
    except OSError:
        pass
    return fields


def cpu_flags() -> set[str]:
    """The CPU's feature flags as ``/proc/cpuinfo`` names them (empty where it cannot be read)."""
    return set(_cpuinfo().get("flags", "").split())


def cpu_vendor() -> str:
    """``vendor_id`` of ``/proc/cpuinfo`` (GenuineIntel, AuthenticAMD, ...; empty where it cannot be read)."""
    return _cpuinfo().get("vendor_id", "")


def apply(name: str | None = None) -> NumericsProfile:
    """Put this process (and every process it starts) under a profile.

    Sets the profile's variables in ``os.environ`` (children inherit them) and ``$SYNTH_NUMERICS``.
    Call it before numpy and torch are imported: OpenBLAS reads its core type when it loads.

    Raises:
        ConfigError: the profile is unknown, or this CPU lacks what it needs.
    """
    profile = get_profile(name)
    flags = cpu_flags()
    missing = [flag for flag in profile.requires if flag not in flags]
    if missing and flags:
        raise ConfigError(f"numerics profile {profile.name} needs CPU flags {', '.join(missing)}, which this CPU "
                          f"lacks; use --numerics baseline (the same bytes on any x86-64 CPU)")
    for var, value in profile.environment().items():
        if value is None:
            os.environ.pop(var, None)
        else:
            os.environ[var] = value
    os.environ[PROFILE_VAR] = profile.name
    if profile.mkl_intel:
        load_mkl_shim()
    else:  # not in the processes this one starts (this one keeps a shim it was started with)
        _preload(None)
    return profile


#: MKL's branch numbers (``mkl_cbwr.h``) as ``MKL_CBWR`` names them.
MKL_BRANCHES = {1: "OFF", 2: "AUTO", 3: "COMPATIBLE", 4: "SSE2", 6: "SSSE3", 7: "SSE4_1", 8: "SSE4_2", 9: "AVX",
                10: "AVX2", 11: "AVX512_MIC", 12: "AVX512", 13: "AVX512_MIC_E1", 14: "AVX512_E1"}
SHIM_SOURCE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "mkl_intel_shim.c")
_SHIM_PREFIX = "mkl-intel-shim-"  # the built shims' file names: this, the source's digest, .so


def mkl_shim_path() -> str:
    """The built :data:`SHIM_SOURCE` (``synth/mkl_intel_shim.c``), compiled with ``$CC`` (default ``cc``) once per
    source into ``$SYNTH_CACHE`` (default ``~/.cache/synth``) and reused.

    Raises:
        ConfigError: it cannot be built (no C compiler), in one line.
    """
    import hashlib
    import subprocess

    with open(SHIM_SOURCE, "rb") as handle:
        digest = hashlib.sha256(handle.read()).hexdigest()[:12]
    folder = os.environ.get("SYNTH_CACHE") or os.path.join(os.path.expanduser("~"), ".cache", "synth")
    path = os.path.join(folder, f"{_SHIM_PREFIX}{digest}.so")
    if os.path.exists(path):
        return path
    os.makedirs(folder, exist_ok=True)
    part = f"{path}.{os.getpid()}.part"  # processes starting at once each build their own, one rename wins
    compiler = os.environ.get("CC") or "cc"
    try:
        done = subprocess.run([compiler, "-shared", "-fPIC", "-O2", "-o", part, SHIM_SOURCE], capture_output=True,
                              text=True, timeout=120)
        why = (done.stderr.strip().splitlines() or ["failed"])[-1] if done.returncode else None
    except (OSError, subprocess.TimeoutExpired) as exc:
        why = str(exc)
    if why is not None:
        raise ConfigError(f"numerics: could not build MKL's vendor shim ({compiler} {SHIM_SOURCE}: {why}); the "
                          "profile needs a C compiler once on a CPU that is not Intel's (install gcc, or set CC), "
                          "or run with --numerics native")
    os.replace(part, path)
    return path


def _preload(shim: str | None) -> None:
    """``$LD_PRELOAD`` with ``shim`` first (None: without any shim), the other libraries it names kept."""
    kept = [p for p in os.environ.get("LD_PRELOAD", "").split(":")
            if p and not os.path.basename(p).startswith(_SHIM_PREFIX)]
    paths = [shim, *kept] if shim else kept
    if paths:
        os.environ["LD_PRELOAD"] = ":".join(paths)
    else:
        os.environ.pop("LD_PRELOAD", None)


def load_mkl_shim() -> str | None:
    """Answer MKL's vendor check "Intel" in this process and every process it starts, on a CPU that is not
    Intel's (on an Intel CPU nothing: MKL grants its branches by itself); returns the shim's path, or None.

    The shim (:data:`SHIM_SOURCE`) defines the two functions MKL asks; loaded into the global scope before torch
    (``ctypes`` with ``RTLD_GLOBAL``) its definitions answer libtorch_cpu's calls, and ``$LD_PRELOAD`` does the
    same for children. After torch has loaded it comes too late: :func:`check` then names the branch MKL granted.
    On the AMD EPYC this makes MKL's ``AVX2,STRICT`` branch compute an Intel Xeon's bytes (docs/CAMPAIGNS.md).
    """
    if cpu_vendor() in ("GenuineIntel", ""):
        return None
    import ctypes

    path = mkl_shim_path()
    ctypes.CDLL(path, mode=ctypes.RTLD_GLOBAL)
    _preload(path)
    return path


def mkl_branch() -> str | None:
    """The ``MKL_CBWR`` branch MKL grants this process (``mkl_serv_cbwr_get``), None where torch has no MKL."""
    import ctypes

    import torch

    try:
        lib = ctypes.CDLL(os.path.join(os.path.dirname(torch.__file__), "lib", "libtorch_cpu.so"))
        number = lib.mkl_serv_cbwr_get(1)
    except (OSError, AttributeError):
        return None
    return MKL_BRANCHES.get(number, str(number))


def _openblas_info() -> dict[str, Any]:
    """OpenBLAS's core type and threads as numpy's copy reports them (threadpoolctl), if loaded."""
    try:
        from threadpoolctl import threadpool_info
    except ImportError:
        return {}
    for pool in threadpool_info():
        if pool.get("internal_api") == "openblas":
            return {"openblas_coretype": pool.get("architecture"), "openblas_threads": pool.get("num_threads"),
                    "openblas_version": pool.get("version")}
    return {}


def observed() -> dict[str, Any]:
    """What this process runs with: ATen's dispatch level, torch threads and determinism, the
    variables that select oneDNN's and MKL's paths, and OpenBLAS's core type."""
    out: dict[str, Any] = {}
    if "torch" in sys.modules:
        import torch

        out.update(aten_capability=torch.backends.cpu.get_cpu_capability(), torch_threads=torch.get_num_threads(),
                   deterministic=torch.are_deterministic_algorithms_enabled(), mkl_branch=mkl_branch())
    out.update({var: os.environ.get(var) for var in ("ONEDNN_MAX_CPU_ISA", "MKL_CBWR", "NPY_DISABLE_CPU_FEATURES",
                                                     *_THREAD_VARS)})
    if "numpy" in sys.modules:
        out.update(_openblas_info())
    return out


def check(profile: NumericsProfile) -> dict[str, Any]:
    """Verify that this process computes under ``profile`` and switch on its determinism; return :func:`observed`.

    Raises:
        ConfigError: a library already chose another code path (torch or numpy was loaded before
            :func:`apply`, e.g. by a script that imported them first), naming the mismatch.
    """
    import torch

    wrong = [f"{var}={os.environ.get(var)!r} (profile: {value!r})"
             for var, value in profile.environment().items() if os.environ.get(var) != value]
    want = profile.env.get("ATEN_CPU_CAPABILITY")
    have = torch.backends.cpu.get_cpu_capability()
    if want and have.lower() != {"default": "default", "avx2": "avx2", "avx512": "avx512"}[want]:
        wrong.append(f"torch dispatches {have} kernels (profile: {want})")
    coretype = profile.env.get("OPENBLAS_CORETYPE")
    seen = _openblas_info().get("openblas_coretype")
    if coretype and seen and seen.lower() != coretype.lower():
        wrong.append(f"OpenBLAS runs {seen} kernels (profile: {coretype})")
    branch, granted = (profile.env.get("MKL_CBWR") or "").split(",")[0], mkl_branch()
    if branch and granted and granted != branch:
        wrong.append(f"MKL grants its {granted} branch (profile: {branch})")
    if wrong:
        raise ConfigError(f"this process is not under numerics profile {profile.name}: {'; '.join(wrong)}; start it "
                          "through `synth`, or call synth.numerics.apply() before importing numpy and torch")
    torch.use_deterministic_algorithms(profile.deterministic)
    return observed()


def _torch_builds() -> dict[str, str]:
    """torch's version and the MKL and oneDNN builds compiled into it (from ``torch.__config__.show()``)."""
    import torch

    out = {"torch": torch.__version__}
    for line in torch.__config__.show().splitlines():
        line = line.strip(" -")
        if "Math Kernel Library Version" in line:
            out["mkl"] = line.split("Version", 1)[1].strip()
        elif line.startswith("Intel(R) MKL-DNN"):
            out["onednn"] = line.removeprefix("Intel(R) MKL-DNN").strip()
    return out


def machine_info() -> dict[str, Any]:
    """The CPU model, its vector ISA flags and the numeric libraries' builds, for the manifest."""
    fields = _cpuinfo()
    isa = sorted(f for f in fields.get("flags", "").split() if f.startswith(("avx", "sse", "fma", "amx")))
    # the vendor matters on its own: MKL grants its ISA branches (CNR AVX2, AVX512) on Intel CPUs only, unless
    # its vendor check is answered (load_mkl_shim: the default profile does; README, Numerics)
    return {"cpu_model": fields.get("model name", ""), "cpu_vendor": fields.get("vendor_id", ""), "isa": isa,
            "builds": {**_torch_builds(), **{
        k: v for k, v in _openblas_info().items() if k == "openblas_version"}}}


def manifest_record(profile: NumericsProfile, seen: dict[str, Any]) -> dict[str, Any]:
    """The manifest's ``numerics`` entry: the profile, what the process ran with, the machine."""
    return {"profile": profile.name, "description": profile.description, "settings": profile.key_payload(),
            "observed": seen, **machine_info()}
