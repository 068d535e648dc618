"""Studies of many runs: sweeps and Monte Carlo (:mod:`.study`, :mod:`.sweep`,
:mod:`.tolerances`) on the runner of many scenes (:mod:`.study_run`, with one point in
:mod:`.study_point`, the local pool and Dask in :mod:`.study_backends` and the cache in
:mod:`.cache`), the stress grid (:mod:`.stress`), the capacitance what-if (:mod:`.whatif`),
the benchmark (:mod:`.bench`, with its plan :mod:`.bench_plan`, its scoring
:mod:`.bench_score` and the start-up times :mod:`.startup`), the findings (:mod:`.findings`)
and the process pool they share (:mod:`.pool`)."""
