"""The fidelity ladder below the device models: the reduced model (:mod:`.reduced`), the
averaged flyback (:mod:`.averaged`) and the choice of a level for a scene (:mod:`.ladder`)."""
