"""`python -m rig` is the `rig` command."""

import sys

from rig._entry import main

sys.exit(main())
