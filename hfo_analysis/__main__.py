"""``python -m hfo_analysis`` runs the ``hfo`` command."""

from .cli import run

run()
