"""The fidelity ladder below the device models: the reduced model's tables (:mod:`.tables`,
measured on the decks of :mod:`drive.circuit.characterisation`), its per-pulse core
(:mod:`.pulse_map`, with its state and linear network in :mod:`.network` and the discharge
in :mod:`.discharge`) and its runner (:mod:`.reduced`); the averaged level's tables
(:mod:`.averaged`); and the choice of a level for a scene (:mod:`.ladder`)."""
