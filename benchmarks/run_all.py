"""Run every benchmark, each in its own process (so that timings and peak
memory are its own), into one output folder.

    python benchmarks/run_all.py [--quick] [--out DIR]

Runs ``convergence.py``, ``speed.py``, ``batch.py``, ``discretization.py``
and ``sweep_throughput.py`` in that order with the same ``--quick`` and ``--out``; their tables go to stdout.
Exit status: 0 when every script exited 0, else 1 (the others still run).
"""
from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import _common as C

HERE = Path(__file__).resolve().parent
SCRIPTS = ("convergence.py", "speed.py", "batch.py", "discretization.py", "sweep_throughput.py")


def main(argv=None) -> int:
    args = C.parser(__doc__.splitlines()[0]).parse_args(argv)
    failed = []
    t0 = time.perf_counter()
    for script in SCRIPTS:
        cmd = [sys.executable, str(HERE / script), "--out", str(args.out)]
        if args.quick:
            cmd.append("--quick")
        print(f"=== {script}{' --quick' if args.quick else ''}", flush=True)
        rc = subprocess.call(cmd)
        if rc != 0:
            failed.append(f"{script} (exit {rc})")
        print(flush=True)
    print(f"=== done in {time.perf_counter() - t0:.1f} s; outputs in {args.out}"
          + (f"; FAILED: {', '.join(failed)}" if failed else ""))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
