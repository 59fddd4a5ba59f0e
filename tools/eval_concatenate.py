"""Leave-one-out test of the concatenate engine on the shared GRID clips (issue 14).

    python tools/eval_concatenate.py [-o OUTDIR]

For each clip, ``imagehead capture`` makes a set of the speaker from the
*other* clip alone (its images, fitted dominance and motion corpus), then the
held-out clip's sentence is animated from its own audio and transcript
(forced alignment) with the concatenate engine and with the dominance engine
(the speaker's fitted parameters, from the same set), and each landmark lip
gap is correlated with the real speaker's measured aperture
(``aperture_*.csv``) at the best lag within +-3 frames, as tools/eval_grid.py
scores engines. Writes OUTDIR/eval_concatenate.json and a plot like thesis
fig. 5.10 (docs/concatenate_grid.png when run with ``-o docs``' parent
default): the concatenated trajectory against the real one.
"""

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from click.testing import CliRunner

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tools"))

from eval_grid import CLIPS, FPS, best_lag, zscore  # noqa: E402

import imagehead  # noqa: E402
from imagehead.cli import main as cli  # noqa: E402

DATA = ROOT / "tests" / "data" / "grid"


def lip_gap(track, visemes):
    geometry = track.geometry()
    names = list(visemes.names)
    return geometry[:, names.index("lower_inner_mid"), 1] - geometry[:, names.index("upper_inner_mid"), 1]


def held_out(clip, other, out):
    """Scores for `clip` synthesised from a set and corpus captured from `other` alone."""
    speaker = out / f"from_{other}"
    if not (speaker / "visemes.json").exists():
        result = CliRunner().invoke(cli, ["capture", str(DATA / f"{other}.mpg"), "--text", CLIPS[other],
                                          "-o", str(speaker)])
        if result.exit_code != 0:
            raise SystemExit(result.output)
    visemes = imagehead.load_visemes(speaker)
    utterance = imagehead.utterance_from_audio(DATA / f"{clip}.wav", CLIPS[clip])
    real = np.genfromtxt(DATA / f"aperture_{clip}.csv", delimiter=",", names=True)["aperture"]
    scores, series = {}, {}
    for engine in ("concatenate", "dominance"):
        track = imagehead.animate(utterance, visemes, engine=engine, fps=FPS)
        gap = lip_gap(track, visemes)
        first = int(round(track.times[0] * FPS))
        n = min(len(real) - first, len(gap))
        r, lag = best_lag([(gap[:n], real[first:first + n])])
        scores[engine] = {"r": r, "lag": lag}
        series[engine] = gap[:n].tolist()
        if engine == "concatenate":
            scores[engine]["captured"] = track.info["captured"]
            scores[engine]["units"] = track.info["units"]
            series["real"] = real[first:first + n].tolist()
            series["first"] = first
    return scores, series


def plot(results, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(results), 1, figsize=(9, 3.2 * len(results)), squeeze=False)
    for ax, (clip, (scores, series)) in zip(axes[:, 0], results.items(), strict=True):
        t = (series["first"] + np.arange(len(series["real"]))) / FPS
        ax.plot(t, zscore(series["real"]), color="k", lw=2, label="real (tracked aperture)")
        ax.plot(t, zscore(series["concatenate"]), color="tab:red",
                label=f"concatenate, r={scores['concatenate']['r']:.2f} "
                      f"({100 * scores['concatenate']['captured']:.0f}% captured)")
        ax.plot(t, zscore(series["dominance"]), color="tab:blue", ls="--",
                label=f"dominance (fitted), r={scores['dominance']['r']:.2f}")
        ax.set_title(f"{clip}: \"{CLIPS[clip]}\", corpus from the other clip")
        ax.set_xlabel("seconds")
        ax.set_ylabel("lip gap (z-score)")
        ax.legend(fontsize=8, loc="upper right")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-o", "--out", type=Path, default=Path("/tmp/eval_concatenate"))
    parser.add_argument("--plot", type=Path, default=ROOT / "docs" / "concatenate_grid.png")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    clips = list(CLIPS)
    results = {clip: held_out(clip, clips[1 - k], args.out) for k, clip in enumerate(clips)}
    for clip, (scores, _) in results.items():
        c, d = scores["concatenate"], scores["dominance"]
        print(f"{clip}: concatenate r={c['r']:.3f} (lag {c['lag']}, {100 * c['captured']:.0f}% captured), "
              f"dominance r={d['r']:.3f} (lag {d['lag']})")
        print("  units: " + " | ".join(f"{u['phones']} <- {u['from'] or 'dominance'}" for u in c["units"]))
    (args.out / "eval_concatenate.json").write_text(json.dumps({c: s for c, (s, _) in results.items()}, indent=1))
    plot(results, args.plot)
    print(f"plot: {args.plot}")


if __name__ == "__main__":
    main()
