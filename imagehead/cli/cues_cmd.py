"""``imagehead cues``: mouth cues for Rhubarb-, Moho- and game-engine-compatible tools."""

import json
import sys

import click

from .. import cues as cue_module
from ..animate import animate
from ..errors import ImageheadError
from ..visemes import load_visemes
from ._common import load_utterance, speech_options


def emit(kind, **fields):
    """One machine-readable event (Rhubarb's style): a JSON object on its own line on stderr."""
    sys.stderr.write(json.dumps({"type": kind, **fields}) + "\n")
    sys.stderr.flush()


@click.command("cues")
@speech_options
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False),
              help="Cue file: .tsv, .json, .xml (Rhubarb), .dat (Moho/OpenToonz), .csv.")
@click.option("--format", "format_", type=click.Choice(sorted(cue_module.CUE_FORMATS)),
              help="Output format (default: from the suffix). 'weights': per-frame shape weights as CSV.")
@click.option("--shapes", type=click.Choice(cue_module.SHAPE_SETS), default="rhubarb", show_default=True,
              help="Mouth-shape set.")
@click.option("--fps", type=float, default=24.0, show_default=True, help="Frames per second (1-1000).")
@click.option("--min-hold", type=float, default=0.08, show_default=True,
              help="Shortest cue in seconds (closures on p/b/m excepted).")
@click.option("--engine", type=click.Choice(["dominance", "interpolate", "constrained"]), default="dominance",
              show_default=True, help="Trajectory engine.")
@click.option("--visemes", "visemes_dir", type=click.Path(file_okay=False), metavar="DIR",
              help="Viseme set whose shapes drive the trajectory (default: the sample face).")
@click.option("--machine-readable", is_flag=True,
              help="Report start, progress, success or failure as JSON lines on stderr.")
def cues(source, audio, text, tts, voice, rate, tier, alphabet, output, format_, shapes, fps, min_hold, engine,
         visemes_dir, machine_readable):
    r"""Mouth cues from TEXT, --audio with --text, or TIMINGS, for 2D animation tools.

    \b
    Examples:
      imagehead cues "hello world" -o hello.tsv
      imagehead cues --audio take1.wav --text "hello world" -o take1.json
      imagehead cues take1.lab --shapes preston_blair -o take1.dat --fps 24
      imagehead cues "hello world" --shapes oculus --format weights -o weights.csv
    """
    try:
        if machine_readable:
            emit("start", file=audio or source or "", log={"level": "Info", "message": "Generating cues"})
        if not 1 <= fps <= 1000:
            raise click.BadParameter(f"{fps:g} must be from 1 to 1000", param_hint="--fps")
        fmt = cue_module.cue_format_for(output, format_)
        visemes = load_visemes(visemes_dir)
        utterance = load_utterance(source, audio, text, tts, voice, rate, tier, alphabet)
        if machine_readable:
            emit("progress", value=0.5, log={"level": "Info", "message": f"{len(utterance)} phones"})
        track = animate(utterance, visemes, engine=engine, fps=fps)
        made = cue_module.make_cues(track, utterance, visemes, shapes=shapes, min_hold=min_hold)
        weights = None
        if fmt == "weights":
            names, values = cue_module.shape_weights(track, shapes)
            weights = (names, (track.times, values))
        text_out = cue_module.format_cues(made, fmt, fps=fps, duration=utterance.duration, sound_file=audio or "",
                                          rest=cue_module.rest_shape(shapes), weights=weights)
        cue_module.write_cues(output, text_out)
    except (ImageheadError, click.ClickException) as exc:
        if machine_readable:
            message = exc.format_message() if isinstance(exc, click.ClickException) else str(exc)
            emit("failure", reason=message.splitlines()[0])
        if isinstance(exc, click.ClickException):
            raise
        raise click.UsageError(str(exc).splitlines()[0], click.get_current_context()) from None
    if machine_readable:
        emit("success", log={"level": "Info", "message": f"{len(made)} cues -> {output}"})
    else:
        click.echo(f"{len(made)} cues ({shapes}, {fmt}) -> {output}", err=True)
