"""Every writer and plot: the run report (:mod:`.run`, :mod:`.plots`), the study reports
(:mod:`.study`, :mod:`.stress`, :mod:`.whatif`), the golden-check plots (:mod:`.check`) and
the README's generated blocks (:mod:`.readme`)."""
