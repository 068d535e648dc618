"""Golden waveform checks (``drive-sim check``): the case file (:mod:`.case`), the case's
runs and samples (:mod:`.sample`), the gold files, comparisons and derived tolerances
(:mod:`.gold`), the comparison arithmetic and JUnit XML (:mod:`.compare`) and the runner
(:mod:`.run`)."""
