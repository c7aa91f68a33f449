"""``python -m partial_servo.cli``: the console script ``partial-servo``."""

import sys

from partial_servo.cli import main

sys.exit(main())
