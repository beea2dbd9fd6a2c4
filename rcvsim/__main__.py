import sys

from rcvsim.cli import main

sys.exit(main())
