"""SPICE text: the decks of the ngspice levels (:mod:`.deck`) and the guard that lets nothing
but numbers and checked names reach a deck (:mod:`.guard`)."""
