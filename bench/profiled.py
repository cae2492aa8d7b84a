"""Run a bench under a numerics profile, as the pipeline's stages compute: ``PROFILE`` applied before the bench
loads numpy or torch (OpenBLAS and MKL read their variables when they load), then the bench as ``__main__``.

Benches run natively otherwise (the libraries' own choice of code path); a stage of ``synth run`` always runs
under its profile (``--numerics``, default ``avx2``: synth/numerics.py), so a bench of what a user waits for is
this one. The header of every bench names the profile it ran under (``machine`` in bench/_load.py).

    python bench/profiled.py avx2 bench/bench_finetune_row.py --steps 200000
"""

from __future__ import annotations

import runpy
import sys
from pathlib import Path


def main() -> None:
    if len(sys.argv) < 3:
        sys.exit("usage: python bench/profiled.py PROFILE bench/SCRIPT.py [ARGS...]")
    profile, script, *rest = sys.argv[1:]
    from synth import numerics  # loads neither numpy nor torch

    numerics.apply(profile)
    sys.argv = [script, *rest]
    sys.path.insert(0, str(Path(script).resolve().parent))  # the bench's own helpers (_load, _provenance)
    runpy.run_path(script, run_name="__main__")


if __name__ == "__main__":
    main()
