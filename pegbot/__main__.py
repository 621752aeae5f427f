import sys

from pegbot.cli import main

sys.exit(main())
