"""Measure what is lost without a transcript: recognised speech against the transcript's render (issue 20).

    python tools/eval_recognize.py [--data DIR] [--tts] [-o OUT.json]

For each clip (the GRID clips in tests/data/grid, and with ``--tts`` a few
sentences spoken by the embedded TTS, which no choice here was tuned on),
the recording is rendered twice with the bundled face at 25 fps: from its
true transcript (forced alignment, the accurate path) and from the words
recognised without one (``imagehead.speech.recognize``). Measures:

- ``wer``: word error rate of the recognised transcript against the true
  one (Levenshtein over words, as spelled: "too" for "two" is an error).
- ``per``: the same over the phones of the two utterances, silences left
  out: what the face is given.
- ``closures``: every p/b/m of the true transcript's alignment whose time
  the recognised utterance also gives a p, b or m (their phones overlap):
  the frame where each render's lips are most closed in the phone's
  neighbourhood (+-2 frames), and whether the recognised render closes
  within one frame of the transcript's render, as closed (its gap no more
  than a quarter of the way from the bilabial image's gap to the open one).
- ``r``: Pearson correlation of the inner-lip gap (landmark
  ``lower_inner_mid`` y minus ``upper_inner_mid`` y of ``track.geometry()``)
  of the two renders, frame by frame.

Prints one line per clip and the totals; ``-o`` writes everything as JSON.
"""

import argparse
import json
import re
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import imagehead  # noqa: E402
from imagehead.speech import is_silence, load_audio, recognize  # noqa: E402
from imagehead.speech.align import align  # noqa: E402
from imagehead.visemes import load_visemes  # noqa: E402

DATA = ROOT / "tests" / "data" / "grid"
CLIPS = {"swwp2s": "set white with p two soon", "pwij3p": "place white in j three please"}
# Everyday sentences for --tts, written before any measurement and not chosen by their scores.
TTS_SENTENCES = ("please call me when you get home", "my brother bought a new bike last summer",
                 "she put the money back in her purse", "we need more people to help with the project",
                 "the bus was late again this morning")
FPS = 25
BILABIALS = ("p", "b", "m")
NEAR = 2  # frames either side of a bilabial searched for its closure
CLOSED_SHARE = 0.25  # a frame is closed when its gap is within this share of the way from closed to open


def edit_distance(ref, hyp):
    """Levenshtein distance between two sequences."""
    d = np.arange(len(hyp) + 1)
    for i, r in enumerate(ref, 1):
        previous, d[0] = d[0], i
        for j, h in enumerate(hyp, 1):
            previous, d[j] = d[j], min(d[j] + 1, d[j - 1] + 1, previous + (r != h))
    return int(d[-1])


def words(text):
    return re.findall(r"[a-z']+", text.lower())


def spoken_phones(utterance):
    return [p for p in utterance.phones if not is_silence(p)]


def lip_gap(track, names):
    geometry = track.geometry()
    return geometry[:, names.index("lower_inner_mid"), 1] - geometry[:, names.index("upper_inner_mid"), 1]


def closures(truth, heard, gap_truth, gap_heard, closed_gap):
    """The true transcript's bilabials the recogniser also found, with each render's closing frame."""
    found = [(start, end) for phone, start, end in heard if phone in BILABIALS]
    rows = []
    for phone, start, end in truth:
        if phone not in BILABIALS:
            continue
        matched = any(s < end and start < e for s, e in found)
        first, last = int(start * FPS) - NEAR, int(np.ceil(end * FPS)) + NEAR
        first, last = max(first, 0), min(last, len(gap_truth) - 1)
        window = np.arange(first, last + 1)
        at_truth = int(window[np.argmin(gap_truth[window])])
        at_heard = int(window[np.argmin(gap_heard[window])])
        rows.append({"phone": phone, "start": round(start, 3), "end": round(end, 3), "found": matched,
                     "frame_text": at_truth, "frame_heard": at_heard,
                     "gap_text": float(gap_truth[at_truth]), "gap_heard": float(gap_heard[at_heard]),
                     "within_one_frame": bool(matched and abs(at_heard - at_truth) <= 1
                                              and gap_heard[at_heard] <= closed_gap)})
    return rows


def evaluate(name, audio, sr, text, face, names, closed_gap):
    truth = align(audio, sr, text, source=name)
    recognition = recognize(audio, sr, source=name)
    heard = recognition.utterance
    gap_truth = lip_gap(imagehead.animate(truth, face, fps=FPS), names)
    gap_heard = lip_gap(imagehead.animate(heard, face, fps=FPS), names)
    n = min(len(gap_truth), len(gap_heard))
    gap_truth, gap_heard = gap_truth[:n], gap_heard[:n]
    ref, hyp = words(text), words(recognition.text)
    ref_phones, hyp_phones = spoken_phones(truth), spoken_phones(heard)
    return {
        "clip": name, "text": text, "recognised": recognition.text, "marked": recognition.marked_text(),
        "phone_stretches": [list(s) for s in recognition.phone_stretches],
        "wer": edit_distance(ref, hyp) / len(ref), "words": len(ref),
        "per": edit_distance(ref_phones, hyp_phones) / len(ref_phones),
        "closures": closures(truth, heard, gap_truth, gap_heard, closed_gap),
        "r": float(np.corrcoef(gap_truth, gap_heard)[0, 1]),
        "frames": n,
    }


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=DATA, help=f"GRID clips (default {DATA})")
    parser.add_argument("--tts", action="store_true", help="also the embedded TTS's sentences")
    parser.add_argument("-o", "--out", type=Path, help="write the figures as JSON")
    args = parser.parse_args(argv)
    face = load_visemes(None)
    names = list(face.names)
    closed = face.geometry("bilabial")
    opened = face.geometry("open")
    closed_gap = closed[names.index("lower_inner_mid"), 1] - closed[names.index("upper_inner_mid"), 1]
    open_gap = opened[names.index("lower_inner_mid"), 1] - opened[names.index("upper_inner_mid"), 1]
    closed_gap += CLOSED_SHARE * (open_gap - closed_gap)
    inputs = [(clip, *load_audio(args.data / f"{clip}.wav"), text) for clip, text in CLIPS.items()]
    if args.tts:
        for sentence in TTS_SENTENCES:
            spoken = imagehead.utterance_from_text(sentence)
            inputs.append((f"tts: {sentence}", spoken.audio, spoken.sr, sentence))
    results = [evaluate(name, audio, sr, text, face, names, closed_gap) for name, audio, sr, text in inputs]
    for result in results:
        found = [c for c in result["closures"] if c["found"]]
        good = sum(c["within_one_frame"] for c in found)
        print(f"{result['clip']}: WER {result['wer']:.2f} ({result['words']} words), PER {result['per']:.2f}; "
              f"closures within one frame {good} of {len(found)} found ({len(result['closures'])} in the "
              f"transcript); lip-gap r {result['r']:.3f}\n    heard: {result['marked']!r}")
    for label, group in (("GRID", results[:len(CLIPS)]), ("TTS", results[len(CLIPS):])):
        if not group:
            continue
        found = [c for r in group for c in r["closures"] if c["found"]]
        wer = sum(r["wer"] * r["words"] for r in group) / sum(r["words"] for r in group)
        good = sum(c["within_one_frame"] for c in found)
        total = sum(len(r["closures"]) for r in group)
        correlations = ", ".join(f"{r['r']:.3f}" for r in group)
        print(f"{label}: WER {wer:.2f} pooled; closures within one frame {good} of {len(found)} found ({total} in "
              f"the transcripts); lip-gap r {correlations}")
    if args.out is not None:
        args.out.write_text(json.dumps({"closed_gap_threshold": float(closed_gap), "clips": results}, indent=1))


if __name__ == "__main__":
    main()
