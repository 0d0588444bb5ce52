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


def jit(fn=None, *, inline=False):
    """
    Compile ``fn`` with numba, cached on disk when the cache directory is writable.

    ``inline=True`` (as ``@jit(inline=True)``): a small helper of other kernels, inlined
    into each caller by numba (no call in their inner loops).
    """
    if fn is None:
        return lambda f: jit(f, inline=inline)
    if numba is None:  # pragma: no cover
        return fn
    options = {'inline': 'always'} if inline else {}
    try:
        return numba.njit(cache=True, **options)(fn)
    except RuntimeError:  # pragma: no cover - no writable cache location
        return numba.njit(**options)(fn)
