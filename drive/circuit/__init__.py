"""SPICE text. One writer turns PySpice circuits into decks (:mod:`.netlist`); on it, the
decks of the device and switch levels and the presets (:mod:`.deck`), of the averaged level
(:mod:`.averaged`) and the characterisation decks of the table levels
(:mod:`.characterisation`); the board's DC facts as its libraries define them
(:mod:`.board`). What may reach a deck is guarded below, in :mod:`drive.deckguard`."""
