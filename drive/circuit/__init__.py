"""SPICE text: the decks of the device and switch levels (:mod:`.deck`), of the averaged
level (:mod:`.averaged`), and the board's DC facts as its libraries define them
(:mod:`.board`). What may reach a deck is guarded below, in :mod:`drive.deckguard`."""
