"""ngspice as a batch subprocess (:mod:`.ngspice`: run a deck, read its raw file) and the
retries with safer settings when a run fails to converge (:mod:`.recovery`)."""
