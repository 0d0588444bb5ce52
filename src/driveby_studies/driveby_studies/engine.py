"""
Task engine of the studies: ``map_cases`` runs a study's cases serially or on Dask.

The engine itself lives in :mod:`driveby_common.engine` (the lowest layer), because batch
replay in ``modeshape_estimator`` uses it too and ``driveby_studies`` sits above that
package; a study imports it from here::

    from driveby_studies.engine import map_cases
    rows = map_cases(run, cases, workers=2)     # == [run(c) for c in cases]
"""
from driveby_common.engine import (CaseError, dask_client, EngineError, map_cases,
                                   Progress, progress_stream)

__all__ = ['CaseError', 'dask_client', 'EngineError', 'map_cases', 'Progress',
           'progress_stream']
