import sys

from lemsim.launch import main

sys.exit(main())
