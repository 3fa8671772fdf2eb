"""Allow ``python -m gaitcli``."""

from gaitcli.cli import main

if __name__ == "__main__":
    main()
