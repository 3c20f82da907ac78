"""``python -m affectmotion.cli``: the same as the ``affectmotion`` command."""

import sys

from affectmotion.cli.main import main

sys.exit(main())
