"""``python -m hatp.cli``: the ``hatp`` command (how ``hatp up`` starts its nodes)."""

from hatp.cli import main

main()
