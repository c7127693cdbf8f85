import sys

from stripescan.cli import main

sys.exit(main())
