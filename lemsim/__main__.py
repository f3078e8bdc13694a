import sys

from lemsim.cli import main

sys.exit(main())
