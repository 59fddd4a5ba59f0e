"""``imagehead say``, ``sync`` and ``render``: speech in, a talking face out."""

import warnings

import click

from ..pipeline import render_timings, say, sync
from ..render import FoldWarning
from ._common import (
    engine_options,
    force_option,
    fps_option,
    kernel_option,
    pop_engine_options,
    progress_bar,
    quiet,
    report,
    reports_errors,
    timing_options,
    tts_options,
)

OUTPUT_HELP = ("Output: .mp4/.mov (H.264 + AAC), .webm (VP9 + Opus), a directory or name_%05d.png/.exr "
               "(frames), .json/.csv (the track), .tsv/.xml/.dat (mouth cues); with --mesh also .glb and "
               "name_%05d.obj/.ply.")


def output_options(command):
    """Options shared by the three rendering commands."""
    for option in reversed([
        click.option("-o", "--output", required=True, type=click.Path(), help=OUTPUT_HELP),
        click.option("--size", metavar="W[xH]", help="Output size, aspect kept (default: the images' size)."),
        kernel_option,
        click.option("--mesh", metavar="FILE.glb",
                     help="3D mode: a GLB head with one morph target per viseme ('sample': the bundled head)."),
        fps_option(25.0),
    ]):
        command = option(command)
    return engine_options(command)


def _run(function, *args, **kwargs):
    """Call a pipeline function with the command's options; report its warnings, notes and summary."""
    options = pop_engine_options(kwargs)
    kwargs["visemes"] = kwargs.pop("visemes_dir")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", FoldWarning)
        summary = function(*args, progress=progress_bar(), **kwargs, **options)
    if quiet():
        return summary
    for warning in caught:
        click.echo(f"imagehead: warning: {warning.message}", err=True)
    for note in summary.notes:
        click.echo(f"imagehead: note: {note}", err=True)
    report(str(summary))
    return summary


@click.command("say")
@click.argument("text")
@output_options
@tts_options
@reports_errors
def say_command(text, **kwargs):
    """Speak TEXT and render the talking face with the speech in it.

    \b
    Examples:
      imagehead say "hello world" -o hello.mp4
      imagehead say "hello world" -o frames/ --size 256
      imagehead say "bob bought a map" --engine constrained --articulation 0.3 -o bob.mp4
      imagehead say "bob bought a map" --mesh sample -o bob.glb
    """
    _run(say, text, kwargs.pop("output"), **kwargs)


@click.command("sync")
@click.argument("audio", type=click.Path(dir_okay=False))
@click.option("--text", required=True, help="Transcript of AUDIO.")
@force_option
@output_options
@reports_errors
def sync_command(audio, text, **kwargs):
    """Align recorded speech AUDIO to --text and render the talking face with it.

    \b
    Examples:
      imagehead sync take1.wav --text "hello world" -o take1.mp4
      imagehead sync take1.wav --text "hello world" -o take1.json
    """
    _run(sync, audio, text, kwargs.pop("output"), **kwargs)


@click.command("render")
@click.argument("timings", type=click.Path(dir_okay=False))
@click.option("--audio", type=click.Path(dir_okay=False), help="The recording the timings describe.")
@timing_options
@output_options
@reports_errors
def render_command(timings, **kwargs):
    """Render phone TIMINGS (.segs .lab .TextGrid .csv .json), with --audio muxed in when given.

    \b
    Examples:
      imagehead render take1.TextGrid --audio take1.wav -o take1.mp4
      imagehead render take1.lab -o take1.webm --fps 30
    """
    _run(render_timings, timings, kwargs.pop("output"), **kwargs)
