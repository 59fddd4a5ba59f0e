"""Options and error handling shared by the commands."""

import functools
from pathlib import Path

import click

from ..errors import ImageheadError
from ..speech import (
    TTS_ENGINES,
    is_timing_path,
    utterance_from_audio,
    utterance_from_text,
    utterance_from_timings,
)


def reports_errors(command):
    """Turn imagehead's exceptions into one line on stderr and exit status 2."""

    @functools.wraps(command)
    def wrapper(*args, **kwargs):
        try:
            return command(*args, **kwargs)
        except ImageheadError as exc:
            raise click.UsageError(str(exc).splitlines()[0], click.get_current_context()) from None

    return wrapper


def speech_options(command):
    """Options that choose and configure the speech front end."""
    options = [
        click.argument("source", required=False, metavar="(TEXT | TIMINGS)"),
        click.option("--audio", type=click.Path(dir_okay=False), metavar="AUDIO",
                     help="Recorded speech: aligned to --text, or attached to TIMINGS."),
        click.option("--text", metavar="TEXT", help="Transcript of --audio."),
        click.option("--tts", type=click.Choice(TTS_ENGINES), default="espeak", show_default=True,
                     help="Text-to-speech engine for TEXT."),
        click.option("--voice", metavar="VOICE",
                     help="TTS voice or language (espeak: en-us, en, de, fr...; festival: kal_diphone...)."),
        click.option("--rate", type=click.IntRange(80, 450), default=175, show_default=True,
                     help="espeak speaking rate, words per minute."),
        click.option("--tier", metavar="NAME", help="TextGrid tier holding the phones."),
        click.option("--alphabet", type=click.Choice(["arpabet", "mrpa", "ipa"]), default="arpabet",
                     show_default=True, help="Alphabet of the labels in TIMINGS."),
    ]
    for option in reversed(options):
        command = option(command)
    return command


def engine_options(command):
    """Options that choose the face and the trajectory engine."""
    from ..trajectory import ENGINE_NAMES

    options = [
        click.option("--visemes", "visemes_dir", type=click.Path(file_okay=False), metavar="DIR",
                     help="Viseme set directory (default: the bundled sample face)."),
        click.option("--engine", type=click.Choice(ENGINE_NAMES), default="dominance", show_default=True,
                     help="Trajectory engine."),
        click.option("--articulation", type=click.FloatRange(0.0, 1.0), default=0.5, show_default=True,
                     help="Constrained engine: 0 hypo- to 1 hyper-articulated (sets the acceleration bound)."),
        click.option("--relax", is_flag=True,
                     help="Constrained engine: raise the acceleration bound where the ranges cannot be met."),
        click.option("--fps", type=float, default=25.0, show_default=True, help="Frames per second."),
        click.option("--variance", type=float, default=0.99, show_default=True,
                     help="Share of shape variance the PCA model keeps."),
    ]
    for option in reversed(options):
        command = option(command)
    return command


def check_fps(fps):
    if not (fps > 0 and fps <= 1000):
        raise click.BadParameter(f"{fps:g} must be in (0, 1000]", param_hint="--fps")


def load_utterance(source, audio, text, tts, voice, rate, tier, alphabet):
    """Run the front end the arguments ask for: TEXT, --audio/--text or TIMINGS."""
    if source is not None and is_timing_path(source):
        if text is not None:
            raise click.UsageError("--text goes with --audio for alignment, not with a timing file")
        if not Path(source).exists():
            raise click.UsageError(f"timing file {source!r} does not exist")
        return utterance_from_timings(source, audio=audio, tier=tier, alphabet=alphabet)
    if audio is not None:
        if source is not None:
            raise click.UsageError("give either TEXT or --audio with --text, not both "
                                   "(the transcript goes in --text)")
        if text is None:
            raise click.UsageError("--audio needs its transcript in --text")
        return utterance_from_audio(audio, text)
    if text is not None:
        raise click.UsageError("--text is the transcript of --audio; to synthesize, give TEXT as the argument")
    if source is None:
        raise click.UsageError("give TEXT to speak, --audio with --text, or a timing file")
    return utterance_from_text(source, tts=tts, voice=voice, rate=rate)
