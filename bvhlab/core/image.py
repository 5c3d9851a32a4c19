"""Writing pictures: float RGB buffers to PNG (sRGB) through OpenImageIO."""

from __future__ import annotations

import os

import numpy as np


def linear_to_srgb(rgb: np.ndarray) -> np.ndarray:
    """Encode linear values in [0, 1] with the sRGB transfer curve."""
    rgb = np.clip(rgb, 0.0, 1.0)
    return np.where(rgb <= 0.0031308, 12.92 * rgb, 1.055 * rgb ** (1 / 2.4) - 0.055)


def write_png(path, rgb: np.ndarray, srgb: bool = True) -> None:
    """Write an (H, W, 3) or (H, W) float image in [0, 1] as an 8-bit PNG."""
    import OpenImageIO as oiio

    rgb = np.asarray(rgb, np.float32)
    if rgb.ndim == 2:
        rgb = rgb[..., None]
    if rgb.ndim != 3 or rgb.shape[2] not in (1, 3, 4):
        raise ValueError(f"image must be (H, W), (H, W, 3) or (H, W, 4), got {rgb.shape}")
    pixels = np.round(255 * (linear_to_srgb(rgb) if srgb else np.clip(rgb, 0, 1))).astype(np.uint8)
    path = os.fspath(path)
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    out = oiio.ImageOutput.create(path)
    if out is None:
        raise ValueError(f"{path}: OpenImageIO cannot write it: {oiio.geterror()}")
    spec = oiio.ImageSpec(pixels.shape[1], pixels.shape[0], pixels.shape[2], "uint8")
    out.open(path, spec)
    out.write_image(np.ascontiguousarray(pixels))
    out.close()


def write_exr(path, rgb: np.ndarray) -> None:
    """Write an (H, W, 3) float image (linear, any range) as a float32 OpenEXR file."""
    import OpenImageIO as oiio

    rgb = np.ascontiguousarray(rgb, np.float32)
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"image must be (H, W, 3), got {rgb.shape}")
    path = os.fspath(path)
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    out = oiio.ImageOutput.create(path)
    if out is None:
        raise ValueError(f"{path}: OpenImageIO cannot write it: {oiio.geterror()}")
    out.open(path, oiio.ImageSpec(rgb.shape[1], rgb.shape[0], 3, "float"))
    out.write_image(rgb)
    out.close()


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
