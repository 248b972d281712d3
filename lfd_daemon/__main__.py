import sys

from lfd_daemon.cli import main

sys.exit(main())
