"""``python -m gripdrive`` is the ``gripdrive`` command."""

from .cli import main

raise SystemExit(main())
