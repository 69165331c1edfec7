"""Generate the README's command reference from the click objects, so the docs cannot drift.

The reference is the text between ``<!-- BEGIN COMMAND REFERENCE -->`` and
``<!-- END COMMAND REFERENCE -->`` in README.md: an index of the commands, then each command's
own ``--help-all`` rendered at a fixed width (so the output does not depend on the terminal).

Usage::

    python -m dynid.cli.reference --write README.md   # rewrite the block (what `make docs` runs)
    python -m dynid.cli.reference --check README.md   # exit 1 when the block is stale
    python -m dynid.cli.reference                     # print the block on stdout
"""

from __future__ import annotations

from pathlib import Path

import click

BEGIN = "<!-- BEGIN COMMAND REFERENCE -->"
END = "<!-- END COMMAND REFERENCE -->"
WIDTH = 100
"""Help is rendered at this fixed width: the README must not depend on who ran `make docs`."""


class ReferenceError(Exception):
    """The README has no (or a broken) reference block."""


def _help_text(command: click.Command, info_name: str, parent: click.Context | None) -> str:
    # context_settings (e.g. `-h` as a help option) are applied by make_context, which parses
    # arguments; apply them by hand instead.
    settings = {**command.context_settings, "terminal_width": WIDTH, "max_content_width": WIDTH}
    ctx = click.Context(command, info_name=info_name, parent=parent, **settings)
    ctx.meta["dynid.help_all"] = True  # the reference lists every option (`--help-all`)
    return command.get_help(ctx).rstrip()


def _anchor(name: str) -> str:
    # GitHub's anchor for a heading "`dynid solve`": lower case, backticks dropped, spaces → dashes.
    return f"dynid-{name}"


def render_reference() -> str:
    """The Markdown reference block (without the BEGIN/END markers), ending with a newline.

    Commands come in the group's order (`dynid.cli.main.COMMANDS`); a command whose module
    cannot be imported is listed as missing, so a check against a complete README fails.
    """
    from dynid.cli.main import COMMAND_SUMMARIES, COMMANDS, cli

    root = click.Context(
        cli,
        info_name="dynid",
        **{**cli.context_settings, "terminal_width": WIDTH, "max_content_width": WIDTH},
    )
    parts = [
        "<!-- Generated from the click commands by `make docs` "
        "(python -m dynid.cli.reference --write README.md); do not edit by hand. -->",
        "",
        "Commands: " + " · ".join(f"[`{name}`](#{_anchor(name)})" for name in COMMANDS),
        "",
        "### `dynid`",
        "",
        "```text",
        _help_text(cli, "dynid", None),
        "```",
    ]
    for name in COMMANDS:
        parts += ["", f"### `dynid {name}`", "", COMMAND_SUMMARIES.get(name, ""), ""]
        command = cli.get_command(root, name)
        if command is None:
            parts.append("*Not available in this build (its module is missing).*")
            continue
        parts += ["```text", _help_text(command, name, root), "```"]
    return "\n".join(parts) + "\n"


def split_readme(text: str) -> tuple[str, str, str]:
    """(before the block incl. BEGIN, the block, END and after). Raises ReferenceError."""
    start = text.find(BEGIN)
    stop = text.find(END)
    if start < 0 or stop < 0 or stop < start or text.count(BEGIN) != 1 or text.count(END) != 1:
        raise ReferenceError(f"needs exactly one {BEGIN} line followed by one {END} line")
    head = start + len(BEGIN)
    return text[:head], text[head:stop], text[stop:]


def updated_readme(text: str, reference: str | None = None) -> str:
    """`text` with its reference block replaced by `reference` (default: freshly rendered)."""
    before, _, after = split_readme(text)
    return before + "\n" + (reference if reference is not None else render_reference()) + after


@click.command(context_settings={"help_option_names": ["-h", "--help"]})
@click.argument("readme", required=False, type=click.Path(dir_okay=False, path_type=Path))
@click.option("--write", "mode", flag_value="write", help="Rewrite the reference block of README in place.")
@click.option("--check", "mode", flag_value="check", help="Exit 1 if the reference block of README is stale.")
def main(readme: Path | None, mode: str | None) -> None:
    """Print, write (--write README.md) or check (--check README.md) the command reference.

    \b
    Example:
      python -m dynid.cli.reference --check README.md
    """
    if mode is None:
        click.echo(render_reference(), nl=False)
        return
    readme = readme or Path("README.md")
    try:
        text = readme.read_text(encoding="utf-8")
        new = updated_readme(text)
    except OSError as exc:
        raise click.ClickException(f"{readme}: cannot be read ({exc.strerror})") from None
    except ReferenceError as exc:
        raise click.ClickException(f"{readme}: {exc}") from None
    if mode == "check":
        if new != text:
            raise click.ClickException(
                f"{readme}: the command reference is stale; run `make docs` "
                "(python -m dynid.cli.reference --write README.md)"
            )
        click.echo(f"{readme}: the command reference is up to date", err=True)
        return
    if new != text:
        from dynid.pipeline.common.atomic import write_text

        write_text(readme, new)
        click.echo(f"{readme}: command reference rewritten", err=True)
    else:
        click.echo(f"{readme}: command reference already up to date", err=True)


if __name__ == "__main__":
    main(prog_name="python -m dynid.cli.reference")
