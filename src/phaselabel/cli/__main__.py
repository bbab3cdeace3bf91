"""``python -m phaselabel.cli``."""

from phaselabel.cli import main

raise SystemExit(main())
