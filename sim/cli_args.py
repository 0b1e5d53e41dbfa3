"""Argument types and the parser shared by the command-line scripts."""

from __future__ import annotations

import argparse


def whole_number(minimum: int):
    """An argparse type: a whole number >= `minimum`."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"{value} must be >= {minimum}")
        return value
    return parse


BAD_INPUT_EXIT = 2  # the scripts' exit status for bad input


class OneLineParser(argparse.ArgumentParser):
    """argparse whose errors are one line `error: ...` on stderr (exit 2), not the usage block."""

    def error(self, message: str):  # noqa: D401 - argparse's hook
        self.exit(BAD_INPUT_EXIT, f"error: {message} (see --help)\n")
