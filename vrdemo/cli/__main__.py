"""`python -m vrdemo.cli ...`: the `vrdemo` command."""

from vrdemo.cli import run

run()
