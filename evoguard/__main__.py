import sys

from evoguard.cli import main

sys.exit(main())
