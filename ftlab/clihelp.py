"""The help formatter every ``ftlab`` subcommand uses: descriptions and
epilogs kept as written, each option's default shown."""
from __future__ import annotations

import argparse


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Adds ``(default: X)`` to an option's help unless the help already
    names its default, the option is required, or the default is None
    (an automatic choice the help text explains)."""

    def _get_help_string(self, action):
        text = action.help or ""
        if "default" in text or action.default in (None, argparse.SUPPRESS) or action.required:
            return text
        if action.option_strings or action.nargs in ("?", "*"):
            return text + " (default: %(default)s)"
        return text
