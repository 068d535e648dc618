"""Scenes: the data model of a board and its drive (:mod:`.model`), loaded from TOML and
checked field by field, and dotted paths into it (:mod:`.paths`)."""
