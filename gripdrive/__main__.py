"""``python -m gripdrive`` is the ``gripdrive`` command."""

from .app.cli import main

raise SystemExit(main())
