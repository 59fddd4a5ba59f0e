"""``python -m imagehead``: the command line."""

from .cli import main

main(prog_name="imagehead")
