"""One error type for bad input, and the CLI wrapper that turns it into a one-line message."""
from __future__ import annotations

import sys
from typing import Callable


class GrabsError(Exception):
    """Bad input or configuration: the message names the problem in one line."""


def run_cli(main: Callable[[list[str] | None], int | None], argv: list[str] | None = None) -> None:
    """Run a CLI entry point; a `GrabsError` prints `error: <message>` and exits with status 2."""
    try:
        code = main(argv)
    except GrabsError as exc:
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(2)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        sys.exit(130)
    sys.exit(int(code or 0))
