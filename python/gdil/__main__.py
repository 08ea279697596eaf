"""``python -m gdil`` is the ``gdil`` command."""

from .cli import main

raise SystemExit(main())
