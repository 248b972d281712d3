import sys

from lfd_daemon.cli import main

if __name__ == "__main__":  # not when imported (a spawned child process imports it)
    sys.exit(main())
