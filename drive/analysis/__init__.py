"""From waveforms to answers: the metrics of one actuation cycle, part stress and the charge
and energy books (:mod:`.metrics`), the run's validity limits (:mod:`.validity`), the
warning flags (:mod:`.guards`) and the verdict in words (:mod:`.verdict`)."""
