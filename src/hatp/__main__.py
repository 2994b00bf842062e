"""``python -m hatp``: the ``hatp`` command."""

from hatp.cli import main

main()
