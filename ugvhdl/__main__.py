"""``python -m ugvhdl``: the same command line as the ``ugvhdl`` script."""

from .cli import main

main()
