"""Golden waveform checks (``drive-sim check``): case files (:mod:`.case`), the comparison
of a run with its gold (:mod:`.compare`) and the runner (:mod:`.run`)."""
