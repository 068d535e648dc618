"""``python -m drive.cli``: the ``drive-sim`` command."""

from drive.cli import main

main()
