"""Parameter sweeps: every grid point is a full ``run`` of a scene with some values overridden.

``lcetaichi sweep SCENE --grid KEY=A:B:N --grid KEY=v1,v2 ...`` runs the cartesian product of
the axes, on local worker processes (``concurrent.futures`` with the ``spawn`` context: one
Taichi runtime per process) or, with ``--scheduler ADDRESS``, on a Dask distributed cluster.
Both call the same pure function, ``run_point``, so they give the same rows. SCENE is a scene
file, or a sweep definition file that names a scene and carries its grid (docs/sweeps.md).

    grid.py        grid values (A:B:N, v1,v2,..., arrays) and axes; SweepError
    definition.py  SweepDefinition: scene, preset, --set, axes, points; load_definition
    table.py       the sweep folder: sweep.json, results.csv (ResultsTable, read_results)
    points.py      run_point / run_points: one point or a batch; the thread that owns Taichi
    executors.py   local worker processes and Dask
    runner.py      run_sweep: resume, the table as points end, progress
    plot.py        plot_sweep: the phase diagram, with the beam model's boundary and boundary
                   traces overlaid
    cli.py         ``lcetaichi sweep`` and ``lcetaichi sweep plot DIR``
    threshold.py   ``lcetaichi threshold``: where the outcome changes along one key (bisection
                   of sweep points)
    boundary.py    ``lcetaichi threshold ... --across``: a boundary, one threshold search per
                   value of a second key (boundary.json)

Nothing here imports Taichi, Dask or matplotlib at import time.
"""
