"""Run every benchmark in this folder (``make bench``): each ``bench_*.py`` has ``main()``."""
import importlib.util
from pathlib import Path
import sys


def main():
    """Import each bench module in name order and call its ``main()``."""
    here = Path(__file__).resolve().parent
    failures = 0
    for path in sorted(here.glob('bench_*.py')):
        spec = importlib.util.spec_from_file_location(path.stem, path)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        print(f'=== {path.stem} ===', flush=True)
        failures += int(bool(module.main()))
    return 1 if failures else 0


if __name__ == '__main__':
    sys.exit(main())
