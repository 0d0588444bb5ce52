"""
Compile every numba kernel of the workspace once, at build time, into the on-disk cache.

``make build`` runs this after colcon: it imports each module that uses
``driveby_common.compiled.jit``, calls its kernels on a tiny input (the same argument types
the nodes and studies use), and checks that every kernel was compiled. ``run.sh`` points
``NUMBA_CACHE_DIR`` at ``ros2_ws/build/numba_cache``, so the first drive of a fresh clone
loads the kernels from the cache instead of compiling them in the middle of the drive.
Exit code 0, or 1 naming a kernel that has no warm-up call here.
"""
import importlib
import os
from pathlib import Path
import sys
import time

ROOT = Path(__file__).resolve().parents[2]
USES_JIT = 'driveby_common.compiled import jit'


def _kernel_modules():
    """Return the dotted names of the modules in ``src/`` that use the jit decorator."""
    names = []
    for package in sorted(p for p in (ROOT / 'src').iterdir() if (p / 'package.xml').is_file()):
        for path in sorted((package / package.name).rglob('*.py')):
            if USES_JIT in path.read_text():
                names.append('.'.join(path.relative_to(package).with_suffix('').parts))
    return names


def _warm_bridge_sim():
    """Integrate a few steps with one sprung mass, then a two-axle drive (Newmark kernels)."""
    import numpy as np
    from bridge_sim.beam import BeamModel
    from bridge_sim.scenario import load_scenario
    from bridge_sim.simulation import integrate, simulate
    model = BeamModel(load_scenario('paper_2ms').bridge)
    chainage = np.linspace(1.0, 1.01, 5)[:, None]
    integrate(model, [1000.0], [170000.0], [0.0], chainage, dt_s=0.001)
    simulate(load_scenario('truck'))


def _warm_events():
    """Refine a tiny synthetic mode with the compiled step fit."""
    from modeshape_estimator import events
    events.warm_up()


def _covered(kernels):
    """
    Return the names of the kernels that are ready: compiled, or called by a ready one.

    A kernel loaded from the cache has its callees compiled into it, so they show no
    signature of their own.
    """
    ready = {name for name, k in kernels.items() if k.signatures}
    grew = True
    while grew:
        called = {c for name in ready for c in kernels[name].py_func.__code__.co_names}
        grew = bool((called & set(kernels)) - ready)
        ready |= called & set(kernels)
    return ready


def _warm_modal_model():
    """Run the oscillator kernel of the model-based two-axle fit on a tiny forcing."""
    from modeshape_estimator.vehicles import modal_model
    modal_model.warm_up()


WARM_UPS = {'bridge_sim.newmark': _warm_bridge_sim,
            'modeshape_estimator.steps.kernel': _warm_events,
            'modeshape_estimator.vehicles.modal_model': _warm_modal_model}


def main():
    """Warm every kernel up; return the exit code."""
    from driveby_common.compiled import numba
    if numba is None:
        print('numba warm-up: numba is not installed; kernels run as Python')
        return 0
    start = time.perf_counter()
    missing = []
    kernels = 0
    for name in _kernel_modules():
        module = importlib.import_module(name)
        if name not in WARM_UPS:
            missing.append(f'{name} (no warm-up call in {Path(__file__).name})')
            continue
        WARM_UPS[name]()
        found = {attr: obj for attr, obj in vars(module).items()
                 if isinstance(obj, numba.core.registry.CPUDispatcher)}
        kernels += len(found)
        missing += [f'{name}.{attr}' for attr in sorted(set(found) - _covered(found))]
    if missing:
        print(f'numba warm-up: not compiled: {", ".join(missing)}', file=sys.stderr)
        return 1
    cache = os.environ.get('NUMBA_CACHE_DIR', '(numba default)')
    print(f'numba warm-up: {kernels} kernels compiled or loaded in '
          f'{time.perf_counter() - start:.1f} s (cache: {cache})')
    return 0


if __name__ == '__main__':
    sys.exit(main())
