import sys

from nova.cli import main

sys.exit(main())
