"""``imagehead say``, ``sync`` and ``render``: speech in, a talking face out."""

import sys
import warnings

import click

from ..pipeline import render_timings, say, sync
from ..render import FoldWarning
from ._common import check_fps, engine_options, reports_errors

OUTPUT_HELP = ("Output: .mp4/.mov (H.264 + AAC), .webm (VP9 + Opus), a directory or name_%05d.png/.exr "
               "(frames), .json/.csv (the track).")


def output_options(command):
    """Options shared by the three rendering commands."""
    options = [
        click.option("-o", "--output", required=True, type=click.Path(), help=OUTPUT_HELP),
        click.option("--size", metavar="W[xH]", help="Output size, aspect kept (default: the images' size)."),
        click.option("--kernel", type=click.Choice(["tps", "inverse_multiquadric", "multiquadric", "gaussian"]),
                     default="tps", show_default=True, help="RBF kernel of the warps."),
        click.option("--mesh", metavar="FILE.glb",
                     help="3D mode: a GLB head with one morph target per viseme ('sample': the bundled head). "
                          "Adds outputs .glb (morph-weight animation) and name_%05d.obj/.ply."),
    ]
    for option in reversed(options):
        command = option(command)
    return engine_options(command)


def _run(function, *args, fps, **kwargs):
    check_fps(fps)
    bar = None
    if sys.stderr.isatty():
        def progress(done, total):
            nonlocal bar
            if bar is None:
                bar = click.progressbar(length=total, label="rendering", file=sys.stderr)
                bar.__enter__()
            bar.update(1)
        kwargs["progress"] = progress
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", FoldWarning)
        try:
            summary = function(*args, fps=fps, **kwargs)
        finally:
            if bar is not None:
                bar.__exit__(None, None, None)
    for warning in caught:
        click.echo(f"imagehead: warning: {warning.message}", err=True)
    click.echo(str(summary), err=True)
    return summary


def _render_options(visemes_dir, engine, articulation, relax, fps, variance, size, kernel, mesh=None):
    options = dict(visemes=visemes_dir, engine=engine, fps=fps, variance=variance, size=size, kernel=kernel)
    if mesh is not None:
        options = dict(mesh=mesh, engine=engine, fps=fps, variance=variance, size=size)
    if engine == "constrained":
        options.update(articulation=articulation, relax=relax)
    return options


@click.command("say")
@click.argument("text")
@output_options
@click.option("--tts", type=click.Choice(["espeak", "festival"]), default="espeak", show_default=True,
              help="Text-to-speech engine.")
@click.option("--voice", metavar="VOICE", help="TTS voice or language.")
@click.option("--rate", type=click.IntRange(80, 450), default=175, show_default=True,
              help="espeak speaking rate, words per minute.")
@reports_errors
def say_command(text, visemes_dir, engine, articulation, relax, fps, variance, output, size, kernel, mesh, tts,
                voice, rate):
    """Speak TEXT and render the talking face with the speech in it."""
    _run(say, text, output, tts=tts, voice=voice, rate=rate,
         **_render_options(visemes_dir, engine, articulation, relax, fps, variance, size, kernel, mesh))


@click.command("sync")
@click.argument("audio", type=click.Path(dir_okay=False))
@click.option("--text", required=True, help="Transcript of AUDIO.")
@output_options
@reports_errors
def sync_command(audio, text, visemes_dir, engine, articulation, relax, fps, variance, output, size, kernel, mesh):
    """Align recorded speech AUDIO to --text and render the talking face with it."""
    _run(sync, audio, text, output,
         **_render_options(visemes_dir, engine, articulation, relax, fps, variance, size, kernel, mesh))


@click.command("render")
@click.argument("timings", type=click.Path(dir_okay=False))
@click.option("--audio", type=click.Path(dir_okay=False), help="The recording the timings describe.")
@click.option("--tier", metavar="NAME", help="TextGrid tier holding the phones.")
@click.option("--alphabet", type=click.Choice(["arpabet", "mrpa", "ipa"]), default="arpabet", show_default=True,
              help="Alphabet of the labels in TIMINGS.")
@output_options
@reports_errors
def render_command(timings, audio, tier, alphabet, visemes_dir, engine, articulation, relax, fps, variance, output,
                   size, kernel, mesh):
    """Render phone TIMINGS (.segs .lab .TextGrid .csv .json), with --audio muxed in when given."""
    _run(render_timings, timings, output, audio=audio, tier=tier, alphabet=alphabet,
         **_render_options(visemes_dir, engine, articulation, relax, fps, variance, size, kernel, mesh))
