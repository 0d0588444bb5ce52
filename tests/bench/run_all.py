"""Run every benchmark in this folder (``make bench``), each ``bench_*.py`` in its own process.

One process per benchmark: run in one interpreter, what an earlier benchmark left behind
(its allocations, numba and BLAS threads) slowed the estimator's timings by 20-45 %.
"""
from pathlib import Path
import subprocess
import sys


def main():
    """Run each bench module in name order as a script; return 1 if any of them failed."""
    here = Path(__file__).resolve().parent
    failed = []
    for path in sorted(here.glob('bench_*.py')):
        print(f'=== {path.stem} ===', flush=True)
        if subprocess.run([sys.executable, str(path)]).returncode != 0:
            failed.append(path.stem)
    if failed:
        print(f'failed: {", ".join(failed)}', flush=True)
    return 1 if failed else 0


if __name__ == '__main__':
    sys.exit(main())
