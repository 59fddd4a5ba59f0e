"""``imagehead fit``: dominance parameters fitted to a captured trajectory (thesis 5.2.1)."""

import csv
import json
from pathlib import Path

import click
import numpy as np

from .._io import write_text_atomic
from ..animate import shape_model
from ..errors import InputError
from ..speech import read_timings
from ..trajectory import make_targets
from ..trajectory.fit import fit_dominance
from ..visemes import load_visemes
from ._common import reports_errors


def read_trajectory(path, *, component=1, column=None):
    """Read (times, values) from a track JSON/CSV of imagehead's, or any CSV with a 'time' column."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"trajectory file {str(path)!r} does not exist")
    if path.suffix.lower() == ".json":
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
            frames = data["frames"]
            times = np.array([f["time"] for f in frames], dtype=float)
            values = np.array([f["params"][component - 1] for f in frames], dtype=float)
        except (ValueError, KeyError, IndexError, TypeError) as exc:
            raise InputError(f"{path}: not an imagehead track with component {component} ({exc})") from None
        return times, values
    try:
        rows = list(csv.reader(path.read_text(encoding="utf-8").splitlines()))
    except UnicodeDecodeError:
        raise InputError(f"{path}: not UTF-8 text") from None
    if len(rows) < 4 or "time" not in rows[0]:
        raise InputError(f"{path}: a trajectory CSV needs a header with a 'time' column and at least 3 rows")
    header = rows[0]
    name = column or ("b1" if "b1" in header else header[-1])
    if name not in header:
        raise InputError(f"{path}: no column {name!r}; columns: {', '.join(header)}")
    try:
        times = np.array([float(r[header.index("time")]) for r in rows[1:] if r], dtype=float)
        values = np.array([float(r[header.index(name)]) for r in rows[1:] if r], dtype=float)
    except (ValueError, IndexError) as exc:
        raise InputError(f"{path}: column {name!r} or 'time' holds something that is not a number ({exc})") from None
    return times, values


@click.command("fit", short_help="Fit dominance functions to a captured trajectory (thesis 5.2.1).")
@click.argument("trajectory", type=click.Path(dir_okay=False))
@click.argument("timings", type=click.Path(dir_okay=False))
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False), help="Parameters (.json).")
@click.option("--component", type=click.IntRange(1, 64), default=1, show_default=True,
              help="Track JSON: which shape component to fit.")
@click.option("--column", help="CSV: the column to fit (default: b1, else the last column).")
@click.option("--visemes", "visemes_dir", type=click.Path(file_okay=False), metavar="DIR",
              help="Viseme set whose phone map labels the targets (default: the sample face).")
@click.option("--iterations", type=click.IntRange(1, 10_000_000), default=8000, show_default=True,
              help="Simulated-annealing steps.")
@click.option("--seconds", type=click.FloatRange(0.1, 3600), default=30.0, show_default=True,
              help="Time limit.")
@click.option("--tier", metavar="NAME", help="TextGrid tier holding the phones.")
@reports_errors
def fit(trajectory, timings, output, component, column, visemes_dir, iterations, seconds, tier):
    r"""Fit dominance functions (eqs. 5.1-5.3) to a captured TRAJECTORY timed by TIMINGS.

    \b
    TRAJECTORY: an imagehead track (.json, .csv) or any CSV with a time column,
    such as a measured lip aperture. One parameter set per viseme label.
    """
    if Path(output).suffix.lower() != ".json":
        raise click.UsageError(f"-o {output!r}: the parameters are written as .json")
    times, values = read_trajectory(trajectory, component=component, column=column)
    utterance = read_timings(timings, tier=tier)
    visemes = load_visemes(visemes_dir)
    targets = make_targets(utterance, visemes, shape_model(visemes))
    result = fit_dominance(times, values, targets.times, targets.labels, iterations=iterations, seconds=seconds)
    data = result.as_dict()
    exaggeration = result.exaggeration(values)
    data["observed_range"] = [float(values.min()), float(values.max())]
    for label, beyond in zip(result.labels, exaggeration, strict=True):
        data["visemes"][label]["beyond_observed_range"] = float(beyond)
    write_text_atomic(output, json.dumps(data, indent=1) + "\n")
    exaggerated = [f"{label} (+{100 * b:.0f}%)" for label, b in zip(result.labels, exaggeration, strict=True)
                   if b > 0.01]
    click.echo(f"fitted {len(result.labels)} visemes in {result.iterations} steps ({result.seconds:.1f} s): rms "
               f"{result.rms:.4g} ({100 * result.relative_rms:.2f}% of the range), c = {result.c:.2f}; targets "
               f"beyond the observed range: {', '.join(exaggerated) or 'none'} -> {output}", err=True)
