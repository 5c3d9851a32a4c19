"""Writing and reading pictures through OpenImageIO: float RGB buffers to PNG (8-bit sRGB) and
EXR (float, linear).

Every writer checks OpenImageIO's ``create``, ``open``, ``write_image`` and ``close`` and goes
through :func:`bvhlab.core.io.atomic_path`, so a failed write (read-only folder, full disk)
raises :class:`OSError` naming the file and never leaves a partial picture over a good one.
"""

from __future__ import annotations

import os

import numpy as np

from bvhlab.core.io import atomic_path

#: Channel counts the writers accept: grey, RGB, RGBA.
CHANNELS = (1, 3, 4)


def linear_to_srgb(rgb: np.ndarray) -> np.ndarray:
    """Encode linear values in [0, 1] with the sRGB transfer curve."""
    rgb = np.clip(rgb, 0.0, 1.0)
    return np.where(rgb <= 0.0031308, 12.92 * rgb, 1.055 * rgb ** (1 / 2.4) - 0.055)


def _as_image(rgb: np.ndarray) -> np.ndarray:
    rgb = np.asarray(rgb, np.float32)
    if rgb.ndim == 2:
        rgb = rgb[..., None]
    if rgb.ndim != 3 or rgb.shape[2] not in CHANNELS:
        raise ValueError(f"image must be (H, W), (H, W, 3) or (H, W, 4), got {rgb.shape}")
    return rgb


def _write_oiio(path: str, pixels: np.ndarray, pixel_format: str) -> None:
    """Write ``pixels`` (H, W, C) to exactly ``path`` with OpenImageIO; raises OSError on any
    failure OpenImageIO reports."""
    import OpenImageIO as oiio

    out = oiio.ImageOutput.create(path)
    if out is None:
        raise OSError(f"{path}: OpenImageIO cannot write this format: {oiio.geterror()}")
    spec = oiio.ImageSpec(pixels.shape[1], pixels.shape[0], pixels.shape[2], pixel_format)
    if not out.open(path, spec):
        raise OSError(f"{path}: cannot open for writing: {out.geterror() or oiio.geterror()}")
    written = out.write_image(np.ascontiguousarray(pixels))
    closed = out.close()
    if not written or not closed:
        raise OSError(f"{path}: write failed: {out.geterror() or oiio.geterror()}")


def write_image(path, pixels: np.ndarray, pixel_format: str) -> None:
    """Write (H, W, C) ``pixels`` to ``path`` (format by extension), atomically and checked.

    Raises :class:`OSError` naming ``path`` when it cannot be written; an existing file at
    ``path`` is then left as it was.
    """
    path = os.fspath(path)
    with atomic_path(path) as temp:
        try:
            _write_oiio(temp, pixels, pixel_format)
        except OSError as err:
            # name the file the user asked for, not the temporary
            raise OSError(str(err).replace(temp, path)) from None


def write_png(path, rgb: np.ndarray, srgb: bool = True) -> None:
    """Write an (H, W, 3) or (H, W) float image in [0, 1] as an 8-bit PNG (sRGB-encoded when
    ``srgb``), atomically; raises :class:`OSError` on a failed write."""
    rgb = _as_image(rgb)
    pixels = np.round(255 * (linear_to_srgb(rgb) if srgb else np.clip(rgb, 0, 1))).astype(np.uint8)
    write_image(path, pixels, "uint8")


def write_exr(path, rgb: np.ndarray) -> None:
    """Write an (H, W, 3) float buffer (linear, any range) as a float EXR, atomically; raises
    :class:`OSError` on a failed write."""
    write_image(path, _as_image(rgb), "float")


def read_image(path, with_bits: bool = False):
    """Read any image OpenImageIO reads as an (H, W, C) float32 array (integer formats scaled to
    [0, 1]); with ``with_bits``, also the bits per channel of the file."""
    import OpenImageIO as oiio

    path = os.fspath(path)
    if not os.path.isfile(path):
        raise ValueError(f"{path}: no such image file")
    buf = oiio.ImageBuf(path)
    if buf.has_error:
        raise ValueError(f"{path}: {buf.geterror()}")
    pixels = buf.get_pixels(oiio.FLOAT)
    if with_bits:
        return pixels, int(buf.spec().format.size()) * 8
    return pixels
