"""``python -m selfmotion.viewer``: see :mod:`selfmotion.viewer.cli`."""

from .cli import main

raise SystemExit(main())
