"""Options renamed so one word has one meaning across commands; the old spellings work for one release.

`dynid.cli.main.LazyGroup` rewrites the command line with `replace_deprecated` before click parses
it, and `options.config_file_defaults` maps the old config keys (`DEPRECATED_KEYS`); each use of an
old spelling prints one deprecation line on stderr. `options.SuggestingChoice` does the same for
renamed choice values (``--derivatives log`` → ``logged``).
"""

from __future__ import annotations

import click

DEPRECATED_OPTIONS: dict[str, dict[str, str]] = {
    "*": {"--limit-check": "--check-positions", "--no-limit-check": "--no-check-positions"},
    "torques": {"--check-limits": "--check-torques"},
    "cartesian": {"--damping": "--dls-damping"},
}
"""Old spelling → new, per command ("*": any command that has the new one). They go in the next
release; until then they work and say so on stderr."""

DEPRECATED_KEYS = {"limit_check": "check_positions", "check_limits": "check_torques"}
"""Config-file keys of the renamed options (same deprecation)."""


def deprecation(old: str, new: str) -> None:
    """The one line on stderr for an old spelling (kept under -q, like every warning)."""
    click.echo(f"warning: {old} is deprecated and goes in the next release; use {new}", err=True)


def replace_deprecated(command_name: str, command: click.Command, args: list[str]) -> list[str]:
    """`args` with the old spellings of renamed options replaced (a deprecation line each)."""
    renames = {**DEPRECATED_OPTIONS["*"], **DEPRECATED_OPTIONS.get(command_name, {})}
    spellings = {
        opt for p in command.params if isinstance(p, click.Option) for opt in (*p.opts, *p.secondary_opts)
    }
    out: list[str] = []
    for index, arg in enumerate(args):
        if arg == "--":
            return [*out, *args[index:]]
        flag, eq, value = arg.partition("=")
        new = renames.get(flag)
        if new is not None and new in spellings and flag not in spellings:
            deprecation(flag, new)
            arg = new + eq + value
        out.append(arg)
    return out
