"""``python -m popsim``: the command line, as the ``popsim`` command."""

from popsim.cli import main

main()
