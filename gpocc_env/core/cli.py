"""What every command line of the project does with an error: one line on stderr, exit status 2.

A user who mistyped a path needs the message, not forty lines of stack; ``--debug`` shows the full
traceback for a bug report. Argument errors go through ``parser.error`` (argparse's usage line and
status 2), so both kinds of failure look alike.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from typing import Any

EXIT_ERROR = 2
EXIT_INTERRUPTED = 130  # 128 + SIGINT, what a shell reports for Ctrl-C


def add_debug_flag(parser: argparse.ArgumentParser) -> None:
    """``--debug``: show the traceback of an error instead of one line."""
    parser.add_argument("--debug", action="store_true", help="show the full traceback of an error")


def run_cli(body: Callable[[], int | None], parser: argparse.ArgumentParser, debug: bool) -> int:
    """``body()``'s exit status (0 for None); an exception becomes one line on stderr and status 2.

    Args:
        body: The command's work, after argument parsing.
        parser: Its parser (its ``prog`` starts the error line).
        debug: Re-raise instead (the ``--debug`` flag), so that the traceback shows.
    """
    try:
        status = body()
    except KeyboardInterrupt:
        if debug:
            raise
        print(f"{parser.prog}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception as exc:
        if debug:
            raise
        print(f"{parser.prog}: error: {one_line(exc)} (--debug shows the traceback)", file=sys.stderr)
        return EXIT_ERROR
    return 0 if status is None else int(status)


def one_line(exc: BaseException) -> str:
    """``exc`` as ``Type: message`` on one line (a multi-line message keeps its first line)."""
    text = str(exc).strip().splitlines()
    message = text[0] if text else ""
    if isinstance(exc, KeyError) and message.startswith("'") and message.endswith("'"):
        message = message[1:-1]
    return f"{type(exc).__name__}: {message}" if message else type(exc).__name__


def json_object_arg(parser: argparse.ArgumentParser, flag: str, text: str | None) -> dict[str, Any] | None:
    """Parse the JSON object a flag was given, or ``parser.error`` naming the flag (None stays None)."""
    if text is None or text == "":
        return None
    try:
        value = json.loads(text)
    except json.JSONDecodeError as exc:
        parser.error(f"{flag}: not valid JSON ({exc.msg} at character {exc.pos}): {text!r}")
    if not isinstance(value, dict):
        parser.error(f"{flag}: expected a JSON object ({{...}}), got {type(value).__name__}: {text!r}")
    return value
