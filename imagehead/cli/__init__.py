"""The ``imagehead`` command line: a thin layer over the public API.

One module per command; each parses, checks and calls library functions.
Library errors (:class:`~imagehead.errors.ImageheadError`) become one line on
stderr and exit status 2, never a traceback.
"""

import logging
import sys

import click

from .. import __version__
from ..errors import ImageheadError
from .cues_cmd import cues
from .fit_cmd import fit
from .inspect_cmd import inspect
from .label_cmd import label
from .phones import phones
from .plot import plot
from .video import render_command, say_command, sync_command

__all__ = ["main"]


class _Main(click.Group):
    """The command group, reporting every error as one line on stderr.

    Click's own usage errors print the usage text and a hint around the
    message; scripts and the people reading them want the message alone, with
    the command it came from.
    """

    def main(self, args=None, prog_name=None, **kwargs):
        kwargs.pop("standalone_mode", None)
        try:
            status = super().main(args, prog_name, standalone_mode=False, **kwargs)
        except click.exceptions.Abort:
            click.echo("imagehead: aborted", err=True)
            sys.exit(1)
        except click.ClickException as exc:
            where = f"imagehead {exc.ctx.info_name}" if getattr(exc, "ctx", None) and exc.ctx.parent else "imagehead"
            click.echo(f"{where}: error: {exc.format_message()}", err=True)
            sys.exit(exc.exit_code)
        except ImageheadError as exc:
            click.echo(f"imagehead: error: {str(exc).splitlines()[0]}", err=True)
            sys.exit(2)
        sys.exit(status if isinstance(status, int) else 0)


@click.group(cls=_Main, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="imagehead")
@click.option("-v", "--verbose", count=True, help="More log messages on stderr (repeatable).")
@click.option("-q", "--quiet", is_flag=True, help="Only errors on stderr.")
def main(verbose, quiet):
    """Talking faces from viseme images and speech."""
    level = logging.ERROR if quiet else (logging.WARNING, logging.INFO, logging.DEBUG)[min(verbose, 2)]
    logging.basicConfig(level=level, format="imagehead: %(message)s")


for command in (say_command, sync_command, render_command, phones, cues, label, inspect, plot, fit):
    main.add_command(command)
