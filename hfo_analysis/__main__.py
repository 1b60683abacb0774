"""``python -m hfo_analysis`` runs the ``hfo`` command."""

from .cli import main

raise SystemExit(main())
