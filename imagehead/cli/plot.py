"""``imagehead plot``: trajectories of the shape components along the phones."""

from pathlib import Path

import click
import numpy as np

from ..animate import animate
from ..visemes import load_visemes
from ._common import check_fps, engine_options, load_utterance, reports_errors, speech_options


@click.command()
@speech_options
@engine_options
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False), help="PNG to write.")
@click.option("--components", type=click.IntRange(1, 12), default=3, show_default=True,
              help="Shape components to draw.")
@reports_errors
def plot(source, audio, text, tts, voice, rate, tier, alphabet, visemes_dir, engine, articulation, relax, fps,
         variance, output, components):
    """Draw the trajectories for TEXT, --audio with --text, or TIMINGS, with the phones along time."""
    from ..display import plot_track

    if Path(output).suffix.lower() != ".png":
        raise click.UsageError(f"-o {output!r}: the picture is a .png")
    check_fps(fps)
    visemes = load_visemes(visemes_dir)
    utterance = load_utterance(source, audio, text, tts, voice, rate, tier, alphabet)
    options = dict(articulation=articulation, relax=relax) if engine == "constrained" else {}
    track = animate(utterance, visemes, engine=engine, fps=fps, variance=variance, **options)
    ranges = None
    if engine == "constrained":
        ranges = np.stack([track.targets.lower, track.targets.upper], axis=2)
        if np.any(track.relaxed > 1):
            click.echo(f"imagehead: note: gamma raised x{', x'.join(f'{r:.2f}' for r in track.relaxed)} "
                       "to meet the ranges", err=True)
    plot_track(track, track.targets, utterance, output, n_components=components, visemes=visemes, ranges=ranges)
    click.echo(f"{len(track)} frames, {len(track.targets)} targets, {engine} -> {output}", err=True)
