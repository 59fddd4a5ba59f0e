"""``imagehead label``: the labelling tool in the browser."""

import json
from pathlib import Path

import click

from ..errors import InputError
from ..visemes.vset import SCHEMA_VERSION
from ._common import reports_errors


@click.command("label")
@click.argument("directory", type=click.Path(file_okay=False), metavar="DIR")
@click.option("--port", type=click.IntRange(0, 65535), default=8765, show_default=True,
              help="Port on 127.0.0.1 (0: any free port).")
@click.option("--no-browser", is_flag=True, help="Do not open a browser; print the address.")
@click.option("--new", "create", is_flag=True, help="Start a new set in DIR from --images.")
@click.option("--images", multiple=True, type=click.Path(dir_okay=False),
              help="With --new: the photographs, one per viseme (repeat the option, or give a shell glob).")
@reports_errors
def label(directory, port, no_browser, create, images):
    r"""Place and check the landmarks of viseme set DIR in the browser.

    \b
    Examples:
      imagehead label my_face/
      imagehead label my_face/ --new --images rest.jpg --images open.jpg --images bilabial.jpg
    """
    from ..label import new_set

    root = Path(directory)
    if create:
        manifest = new_set(root, images)
        click.echo(f"created {manifest} with {len(images)} images; correct the points in the page", err=True)
    elif images:
        raise click.UsageError("--images goes with --new")
    if not root.is_dir():
        raise InputError(f"{directory!r} does not exist (start a set with --new --images ...)")
    manifest = root / "visemes.json"
    if not manifest.is_file():
        raise InputError(f"{directory!r} has no visemes.json (start a set with --new --images ...)")
    try:
        data = json.loads(manifest.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, ValueError) as exc:
        raise InputError(f"{manifest}: not a readable manifest ({exc})") from None
    if isinstance(data, dict) and isinstance(data.get("version"), int) and data["version"] > SCHEMA_VERSION:
        raise InputError(f"{manifest}: schema version {data['version']} is newer than this imagehead reads "
                         f"({SCHEMA_VERSION}); upgrade imagehead")
    from ..label import serve

    serve(root, port=port, open_browser=not no_browser, announce=lambda url: click.echo(
        f"labelling {root} at {url} (Ctrl+C to stop; every change is saved)", err=True))
