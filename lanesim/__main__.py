import sys

from lanesim.cli import main

sys.exit(main())
