"""The `wbqp` command (`python -m wbqp`): signals are caught before the imports, which take
a second or two, so that even an early Ctrl-C ends in one line."""

from __future__ import annotations

import sys

from wbqp.signals import Interrupted, install, restore


def main() -> int:
    handlers = install()
    try:
        from wbqp.cli import main as cli_main

        return cli_main()
    except Interrupted as exc:
        print(exc.message, file=sys.stderr)
        return exc.exit_code
    finally:
        restore(handlers)


if __name__ == "__main__":
    sys.exit(main())
