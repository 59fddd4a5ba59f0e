"""Image files through OpenImageIO: PNG, JPEG, TIFF, EXR, 8-, 16-bit and float."""

from pathlib import Path

import numpy as np

from .._io import atomic_path
from ..errors import InputError

__all__ = ["read_image", "image_size", "image_bits", "write_image"]


def _oiio():
    import OpenImageIO

    return OpenImageIO


def _open(path):
    """Open an image file for reading with OpenImageIO, or raise InputError."""
    oiio = _oiio()
    path = Path(path)
    if not path.is_file():
        raise InputError(f"image {str(path)!r} does not exist")
    image = oiio.ImageInput.open(str(path))
    if image is None:
        raise InputError(f"cannot read image {str(path)!r}: {oiio.geterror().strip() or 'unknown format'}")
    return image


def image_size(path):
    """Return ``(width, height, channels)`` of an image file without reading its pixels.

    Raises
    ------
    InputError
        If the file is missing or not an image OpenImageIO can read.
    """
    image = _open(path)
    spec = image.spec()
    image.close()
    return spec.width, spec.height, spec.nchannels


def image_bits(path):
    """Return the bits per channel an image file stores (8, 16, 32; 16 for half float)."""
    image = _open(path)
    bits = image.spec().format.size() * 8
    image.close()
    return bits


def read_image(path):
    """Read an image as float32 RGB in [0, 1] (EXR values as stored).

    Grey images are repeated to three channels; alpha is dropped (a viseme
    image is a whole frame).

    Returns
    -------
    image : (H, W, 3) float32 ndarray
    """
    oiio = _oiio()
    image = _open(path)
    pixels = image.read_image(oiio.FLOAT)
    image.close()
    if pixels is None:
        raise InputError(f"cannot decode image {str(path)!r}: {oiio.geterror().strip()}")
    pixels = np.asarray(pixels, dtype=np.float32)
    if pixels.ndim == 2:
        pixels = pixels[:, :, None]
    if pixels.shape[2] in (1, 2):
        pixels = np.repeat(pixels[:, :, :1], 3, axis=2)
    return np.ascontiguousarray(pixels[:, :, :3])


def write_image(path, pixels, *, bits=8):
    """Write an (H, W, C) image atomically; ``.exr`` is half float, others `bits` ints.

    Parameters
    ----------
    path : str or os.PathLike
    pixels : (H, W, C) ndarray
        uint8 as is; float in [0, 1] scaled to the integer range.
    bits : {8, 16}
        Integer depth for PNG/TIFF (JPEG is always 8).
    """
    oiio = _oiio()
    path = Path(path)
    pixels = np.asarray(pixels)
    if pixels.ndim == 2:
        pixels = pixels[:, :, None]
    if path.suffix.lower() == ".exr":
        data, fmt = pixels.astype(np.float32), oiio.HALF
    elif pixels.dtype == np.uint8 and bits == 8:
        data, fmt = pixels, oiio.UINT8
    else:
        scale = 255.0 if bits == 8 else 65535.0
        data = np.round(np.clip(pixels.astype(np.float64), 0.0, 1.0) * scale)
        data, fmt = data.astype(np.uint8 if bits == 8 else np.uint16), (oiio.UINT8 if bits == 8 else oiio.UINT16)
    with atomic_path(path) as tmp:
        out = oiio.ImageOutput.create(str(path))
        if out is None:
            raise InputError(f"cannot write images as {path.suffix!r}: {oiio.geterror().strip()}")
        spec = oiio.ImageSpec(data.shape[1], data.shape[0], data.shape[2], fmt)
        if not out.open(str(tmp), spec) or not out.write_image(data):
            message = out.geterror()
            out.close()
            raise InputError(f"cannot write image {str(path)!r}: {message}")
        out.close()
