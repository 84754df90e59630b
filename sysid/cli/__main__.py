"""Allow ``python -m sysid.cli``."""
import sys

from sysid.cli import main

sys.exit(main())
