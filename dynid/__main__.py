"""``python -m dynid``: the same command line as the ``dynid`` script."""

from dynid.cli.main import cli

if __name__ == "__main__":
    cli(prog_name="dynid")
