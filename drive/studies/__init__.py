"""Studies of many runs: sweeps and Monte Carlo (:mod:`.study`, :mod:`.sweep`,
:mod:`.tolerances`), the stress grid (:mod:`.stress`), the capacitance what-if
(:mod:`.whatif`), the benchmark (:mod:`.bench`, with its plan :mod:`.bench_plan`, its
scoring :mod:`.bench_score` and the start-up times :mod:`.startup`), the findings
(:mod:`.findings`) and the process pool they share (:mod:`.pool`)."""
