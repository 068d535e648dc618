"""Studies of many runs: sweeps and Monte Carlo (:mod:`.study`, :mod:`.sweep`,
:mod:`.tolerances`), the stress grid (:mod:`.stress`), the capacitance what-if
(:mod:`.whatif`), the benchmark (:mod:`.bench`), the findings (:mod:`.findings`) and the
process pool they share (:mod:`.pool`)."""
