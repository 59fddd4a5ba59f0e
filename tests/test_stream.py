"""Rendering at the encoder's speed (issue 18): parallel frames, held frames reused, frames as a stream."""

import dataclasses
import os
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

import imagehead
from imagehead.capture.video import read_video_frames
from imagehead.liveliness import liveliness
from imagehead.render import FrameRenderer
from imagehead.render.sinks import ENCODER_NICE, VideoSink
from imagehead.visemes.images import read_image

TIMINGS = ("0 2000000 sil\n2000000 2800000 b\n2800000 5000000 aa\n5000000 5600000 m\n5600000 7000000 uw\n"
           "7000000 17000000 sp\n17000000 17800000 p\n17800000 20000000 iy\n20000000 24000000 sil\n")


@pytest.fixture(scope="module")
def held(tmp_path_factory):
    """A one-second pause in the middle (at rest, nothing to move)."""
    path = tmp_path_factory.mktemp("t") / "pause.lab"
    path.write_text(TIMINGS)
    return imagehead.read_timings(path), path


def test_parallel_frames_are_byte_identical_to_sequential(tmp_path, spoken):
    outputs = {}
    for workers in (1, 2, 3):
        video = tmp_path / f"w{workers}.mp4"
        folder = tmp_path / f"w{workers}"
        imagehead.synthesize(spoken, video, workers=workers)
        imagehead.synthesize(spoken, folder, workers=workers)
        outputs[workers] = (video.read_bytes(), [p.read_bytes() for p in sorted(folder.glob("*.png"))])
    assert outputs[1][1] and outputs[1] == outputs[2] == outputs[3]


def test_a_held_pause_reuses_the_previous_frame(held):
    u, _ = held
    v = imagehead.load_visemes()
    model = imagehead.shape_model(v)
    # Breath off: the pause is rest throughout, every frame of it the same.
    track = imagehead.animate(u, v, model=model, rules=imagehead.TargetRules(breath=0.0))
    for workers in (1, 2):
        renderer = FrameRenderer(v, model)
        frames = list(renderer.frames(track, workers=workers))
        inside = [k for k, t in enumerate(track.times) if 0.9 < t < 1.5]
        assert renderer.reused >= len(inside) - 1
        for k in inside[1:]:
            assert frames[k] is frames[k - 1]  # the same array: no work, not even a copy
        # ... and what it reuses is what rendering it would give.
        assert np.array_equal(frames[inside[-1]], renderer.frame(track, inside[-1]))


def test_the_stream_yields_the_frames_the_file_sink_writes(tmp_path, held):
    u, _ = held
    folder = tmp_path / "frames"
    imagehead.synthesize(u, folder)
    written = sorted(folder.glob("*.png"))
    streamed = list(imagehead.frames(u))
    assert len(streamed) == len(written)
    times = [t for t, _ in streamed]
    assert np.allclose(times, np.arange(len(written)) / 25.0)
    for (_, frame), path in zip(streamed, written, strict=True):
        assert np.array_equal(frame, np.round(read_image(path) * 255).astype(np.uint8))


def test_a_pause_with_a_moving_head_makes_its_face_layer_once(held):
    u, _ = held
    v = imagehead.load_visemes()
    model = imagehead.shape_model(v)
    track = imagehead.animate(u, v, model=model, rules=imagehead.TargetRules(breath=0.0))
    track = dataclasses.replace(track, life=liveliness(u, track.times))
    inside = [k for k, t in enumerate(track.times) if 0.9 < t < 1.5]
    sequential = FrameRenderer(v, model)
    frames = [f.copy() for f in sequential.frames(track, workers=1, ahead=0)]
    # The head goes on moving through the pause, so no frame is the one before it ...
    assert sequential.reused == 0 and not any(np.array_equal(frames[k], frames[k - 1]) for k in inside[1:])
    # ... but its mouth is drawn once.
    assert sequential.reused_layers >= len(inside) - 1
    # Which thread draws the mouth first does not change a byte.
    for workers, ahead in ((1, 4), (2, 4), (3, 9)):
        threaded = FrameRenderer(v, model).frames(track, workers=workers, ahead=ahead)
        assert all(np.array_equal(a, b) for a, b in zip(frames, threaded, strict=True))


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="nice levels per thread are Linux's")
def test_the_encoder_runs_below_the_render_and_the_render_keeps_its_priority(tmp_path):
    ours = os.getpriority(os.PRIO_PROCESS, 0)
    with VideoSink(tmp_path / "n.mp4", 64, 64, 25.0, 2) as sink:
        sink.write(np.zeros((64, 64, 3), np.uint8))
        children = [p for p in Path("/proc").glob("[0-9]*") if _parent(p) == os.getpid()]
        encoders = [p for p in children if "ffmpeg" in (p / "comm").read_text()]
        assert len(encoders) == 1
        # Every thread of the encoder: field 19 of /proc/PID/task/TID/stat is the nice level.
        levels = {int((t / "stat").read_text().rsplit(")", 1)[1].split()[16]) for t in (encoders[0] / "task").iterdir()}
        sink.write(np.zeros((64, 64, 3), np.uint8))
    assert levels == {min(ours + ENCODER_NICE, 19)}
    assert os.getpriority(os.PRIO_PROCESS, 0) == ours
    assert len(read_video_frames(tmp_path / "n.mp4")) == 2


def _parent(proc):
    try:
        return int((proc / "stat").read_text().rsplit(")", 1)[1].split()[1])
    except (OSError, ValueError, IndexError):
        return None


def test_a_render_holds_opencv_to_one_thread_and_gives_its_threads_back(held):
    u, _ = held
    before = cv2.getNumThreads()
    stream = imagehead.frames(u)
    next(stream)
    during = cv2.getNumThreads()
    stream.close()
    assert (during, cv2.getNumThreads()) == (1, before)
