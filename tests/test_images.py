"""Image files through OpenImageIO: the pixel contract, reproducible bytes, clear refusals."""

import struct
import time
import zlib

import numpy as np
import pytest

from imagehead import InputError
from imagehead.visemes.images import MAX_IMAGE_PIXELS, image_size, read_image, write_image

RNG = np.random.default_rng(15)
FRAME = RNG.integers(0, 256, size=(24, 32, 3), dtype=np.uint8)
# Half float keeps 11 significant bits: within [0, 1] an error of at most 2**-12.
HALF = 2.0**-12


def _stored_datetime(path):
    import OpenImageIO

    image = OpenImageIO.ImageInput.open(str(path))
    try:
        return image.spec().getattribute("DateTime")
    finally:
        image.close()


def test_identical_pixels_give_identical_bytes(tmp_path):
    suffixes = [".exr", ".tif", ".png"]
    for suffix in suffixes:
        write_image(tmp_path / f"first{suffix}", FRAME)
    time.sleep(1.05)  # a header time stamp would now differ by a second
    for suffix in suffixes:
        write_image(tmp_path / f"second{suffix}", FRAME)
        first, second = tmp_path / f"first{suffix}", tmp_path / f"second{suffix}"
        assert first.read_bytes() == second.read_bytes(), suffix
        assert _stored_datetime(first) is None, suffix
    assert b"capDate" not in (tmp_path / "first.exr").read_bytes()


def test_uint8_frame_in_exr_holds_zero_to_one(tmp_path):
    write_image(tmp_path / "f.exr", FRAME)
    back = read_image(tmp_path / "f.exr")
    assert back.dtype == np.float32 and back.shape == FRAME.shape
    assert 0.0 <= back.min() and back.max() <= 1.0
    np.testing.assert_allclose(back, FRAME / 255.0, rtol=0, atol=HALF)


def test_pixel_contract_for_each_type(tmp_path):
    wide = RNG.integers(0, 65536, size=(8, 8, 3), dtype=np.uint16)
    write_image(tmp_path / "wide.exr", wide)
    np.testing.assert_allclose(read_image(tmp_path / "wide.exr"), wide / 65535.0, rtol=0, atol=HALF)
    unit = RNG.random((8, 8, 3), dtype=np.float32)
    write_image(tmp_path / "unit.exr", unit)
    np.testing.assert_allclose(read_image(tmp_path / "unit.exr"), unit, rtol=0, atol=HALF)
    # uint8 into 16-bit integers: x * 257, which reads back as exactly x / 255.
    write_image(tmp_path / "deep.png", FRAME, bits=16)
    np.testing.assert_allclose(read_image(tmp_path / "deep.png"), FRAME / 255.0, rtol=0, atol=1e-6)
    # uint16 into 8 bits: rounded to the nearest of 256 levels.
    write_image(tmp_path / "shallow.png", wide, bits=8)
    np.testing.assert_allclose(read_image(tmp_path / "shallow.png") * 255, np.round(wide / 257.0), atol=1e-3)
    # Float outside [0, 1] is clipped in integer files.
    write_image(tmp_path / "clip.png", np.array([[[-0.5, 0.5, 2.0]]]))
    np.testing.assert_allclose(read_image(tmp_path / "clip.png")[0, 0], [0, 128 / 255, 1], atol=1e-6)


def test_colour_is_read_as_stored_and_alpha_dropped(tmp_path):
    # A faint alpha (7 of 255) must neither divide the colour on writing nor multiply it on reading.
    rgba = np.dstack([FRAME, np.full(FRAME.shape[:2], 7, np.uint8)])
    write_image(tmp_path / "rgba.png", rgba)
    assert image_size(tmp_path / "rgba.png") == (32, 24, 4)
    np.testing.assert_allclose(read_image(tmp_path / "rgba.png"), FRAME / 255.0, atol=1e-6)
    write_image(tmp_path / "grey.png", FRAME[:, :, 0])
    np.testing.assert_allclose(read_image(tmp_path / "grey.png"), np.repeat(FRAME[:, :, :1] / 255.0, 3, axis=2),
                               atol=1e-6)


def test_truncated_png_is_one_clear_line(tmp_path):
    whole = tmp_path / "whole.png"
    write_image(whole, RNG.integers(0, 256, size=(64, 64, 3), dtype=np.uint8))
    data = whole.read_bytes()
    half = tmp_path / "half.png"
    half.write_bytes(data[: len(data) // 2])
    with pytest.raises(InputError, match=r"cannot read the pixels of image '.*half\.png': the file is truncated") as caught:
        read_image(half)
    assert "\n" not in str(caught.value)
    header = tmp_path / "header.png"
    header.write_bytes(data[:20])  # cut inside IHDR: even the size cannot be read
    for reader in (image_size, read_image):
        with pytest.raises(InputError, match=r"cannot read image '.*header\.png': the file is truncated") as caught:
            reader(header)
        assert "\n" not in str(caught.value)


def _png_header_only(path, width, height):
    """Write a grey 8-bit PNG that declares `width` x `height` but holds only its first row.

    The header is all a size check needs; decoding would fail (truncated), so
    a size error proves the check came before any pixel was read.
    """
    def chunk(kind, body):
        return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))

    row = zlib.compress(bytes(width + 1))
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0))
                     + chunk(b"IDAT", row) + chunk(b"IEND", b""))


def test_absurd_size_is_refused_from_the_header(tmp_path):
    assert MAX_IMAGE_PIXELS == 8192 * 8192
    huge = tmp_path / "huge.png"
    _png_header_only(huge, 16384, 16384)
    assert huge.stat().st_size < 1000
    assert image_size(huge) == (16384, 16384, 1)
    with pytest.raises(InputError, match=r"image '.*huge\.png' is 16384x16384 \(268 megapixels\), more than the "
                                         r"limit of 67 megapixels \(MAX_IMAGE_PIXELS = 67108864\)"):
        read_image(huge)
    # At the limit itself the header passes and the (missing) pixels are what fails.
    edge = tmp_path / "edge.png"
    _png_header_only(edge, 8192, 8192)
    with pytest.raises(InputError, match="truncated"):
        read_image(edge)


def test_directory_missing_or_not_an_image(tmp_path):
    (tmp_path / "frames.png").mkdir()
    (tmp_path / "notes.png").write_text("not a picture\n")
    cases = [("frames.png", r"image '.*frames\.png' is a directory, not an image file"),
             ("gone.png", r"image '.*gone\.png' does not exist"),
             ("notes.png", r"cannot read image '.*notes\.png': not an image file OpenImageIO can read")]
    for name, message in cases:
        for reader in (image_size, read_image):
            with pytest.raises(InputError, match=message) as caught:
                reader(tmp_path / name)
            assert "\n" not in str(caught.value)


@pytest.mark.parametrize(("pixels", "kwargs", "message"), [
    (FRAME, {"bits": 12}, "bits=12 must be 8 or 16"),
    (FRAME.astype(np.int64), {}, "pixels of type int64 cannot be written; give uint8"),
    (np.zeros((4, 4, 5), np.uint8), {}, r"pixels have shape \(4, 4, 5\)"),
    (np.full((4, 4, 3), np.nan, np.float32), {}, "NaN or infinity, which a 8-bit .png file cannot store"),
])
def test_write_refuses_what_it_cannot_write(tmp_path, pixels, kwargs, message):
    with pytest.raises(InputError, match=message):
        write_image(tmp_path / "out.png", pixels, **kwargs)
    assert not list(tmp_path.iterdir())
