"""Start-up of the `jaxgear` command: the answers that should not wait for JAX, against Python and JAX themselves.

Each case is a fresh process of the installed `jaxgear` entry point (the virtual environment's), timed
wall to wall, best of REPEATS, the cases interleaved so that the machine's load falls on all alike:

* `--version`, `--help`, `simulate --help`, a usage mistake (`simulate --rpmm 3000`): issue 27's target is
  under 0.5 s on the AVX2 EPYC; they load neither JAX nor the models (tests/test_startup.py holds that);
* a refusal that needs the model (`simulate --rpm -5`: the speed is the model's to check) and
  `params --model twospeed` (the model loaded and printed, nothing compiled): a command's start-up before
  its first compile, target under 3 s;
* the baselines in the same run: `python -c pass` and `python -c "import jax"`.

Reported: seconds and the ratio of each to `import jax`. Writes benchmarks/results/startup.json.

    .venv/bin/python benchmarks/startup_bench.py
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPEATS = 7
JAXGEAR = str(Path(sys.executable).with_name("jaxgear"))
CASES = {
    "python": [sys.executable, "-c", "pass"],
    "import jax": [sys.executable, "-c", "import jax"],
    "--version": [JAXGEAR, "--version"],
    "--help": [JAXGEAR, "--help"],
    "simulate --help": [JAXGEAR, "simulate", "--help"],
    "usage mistake": [JAXGEAR, "simulate", "--rpmm", "3000", "--out", "a.nc"],
    "model's refusal": [JAXGEAR, "simulate", "--rpm", "-5", "--out", "a.nc"],
    "params (model loaded)": [JAXGEAR, "params", "--model", "twospeed"],
}


def main() -> dict:
    sys.path.insert(0, str(HERE))
    from flops import cpu_line

    best = {name: float("inf") for name in CASES}
    with tempfile.TemporaryDirectory() as scratch:
        for _ in range(REPEATS):
            for name, argv in CASES.items():
                t0 = time.perf_counter()
                subprocess.run(argv, cwd=scratch, capture_output=True)
                best[name] = min(best[name], time.perf_counter() - t0)
    out = dict(machine=cpu_line(), repeats=REPEATS, seconds=best,
               ratio_to_import_jax={k: v / best["import jax"] for k, v in best.items()})
    print(f"start-up on {out['machine']} (best of {REPEATS}, wall s; ratio to `import jax`)")
    for name, t in best.items():
        print(f"  {name:<24} {t:6.2f} s   {out['ratio_to_import_jax'][name]:5.2f}")
    (HERE / "results" / "startup.json").write_text(json.dumps(out, indent=2) + "\n")
    return out


if __name__ == "__main__":
    main()
