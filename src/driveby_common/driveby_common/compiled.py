"""
Compiled inner loops: the one numba decorator of the workspace's kernels.

``bridge_sim.simulation`` (the Newmark integration) and ``modeshape_estimator.events`` (the
step fit's refinement) use :func:`jit`. ``numba`` is the module, or None where it cannot be
imported (then :func:`jit` returns the plain Python function and callers that have a numpy
path take it).
"""
try:  # numba is a requirement of the workspace; the fallback keeps imports working
    import numba
except ImportError:  # pragma: no cover
    numba = None

__all__ = ['jit', 'numba']


def jit(fn):
    """Compile ``fn`` with numba, cached on disk when the cache directory is writable."""
    if numba is None:  # pragma: no cover
        return fn
    try:
        return numba.njit(cache=True)(fn)
    except RuntimeError:  # pragma: no cover - no writable cache location
        return numba.njit(fn)
