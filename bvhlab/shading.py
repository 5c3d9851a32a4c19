"""Stage 7 (article 7): what a shader needs, rebuilt from the 16-byte hit record.

From ``t``, ``u``, ``v`` and the primitive id of a hit, and the mesh's ``TriEx`` data: the hit
point, the barycentrics ``(w, u, v)`` with ``w = 1 - u - v`` (the weights of vertex 0, 1, 2),
the interpolated normal (the face normal where the mesh has none) and the interpolated uv.
Textures are read with OpenImageIO (any format it reads) and sampled bilinearly with wrapping.

uv convention (the OBJ and trimesh one): ``u`` runs left to right, ``v`` bottom to top, so
uv (0, 0) is the bottom-left corner of the image: pixel row ``(1 - v) * height``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .mesh import Mesh
from .rays import Hits, Rays

MODES = ("barycentric", "normal", "uv", "textured")
#: Direction towards the light of the "textured" mode's diffuse shading.
SUN = np.array([0.4, 0.8, 0.45]) / np.linalg.norm([0.4, 0.8, 0.45])


@dataclass
class Surface:
    """Shading data of the hits of a batch of rays (rows for the rays that hit).

    Attributes
    ----------
    ray : (K,) int64
        Which ray each row belongs to.
    point : (K, 3) float32
    barycentric : (K, 3) float32
        Weights of vertex 0, 1, 2: ``(1 - u - v, u, v)``.
    normal : (K, 3) float32
        Unit, interpolated from the vertex normals (face normal without them), facing the ray.
    uv : (K, 2) float32 or None
    """

    ray: np.ndarray
    point: np.ndarray
    barycentric: np.ndarray
    normal: np.ndarray
    uv: np.ndarray | None


def surface(mesh: Mesh, hits: Hits, rays: Rays) -> Surface:
    """Rebuild :class:`Surface` from ``hits`` of ``rays`` against ``mesh``."""
    ray = np.flatnonzero(hits.hit)
    prim = hits.prim[ray]
    u, v = hits.u[ray].astype(np.float64), hits.v[ray].astype(np.float64)
    bary = np.stack([1 - u - v, u, v], axis=1)
    point = rays.origins[ray] + hits.t[ray, None] * rays.directions[ray]
    corners = mesh.corners[prim].astype(np.float64)
    face = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    ex = mesh.tri_ex
    if mesh.normals is not None:
        n = sum(bary[:, k, None] * ex[f"N{k}"][prim] for k in range(3))
    else:
        n = face
    n = n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30)
    facing = np.sign(np.einsum("ij,ij->i", n, rays.directions[ray]))
    n *= np.where(facing > 0, -1.0, 1.0)[:, None]  # towards the viewer
    uv = None
    if mesh.uv is not None:
        uv = sum(bary[:, k, None] * ex[f"uv{k}"][prim] for k in range(3)).astype(np.float32)
    return Surface(ray, point.astype(np.float32), bary.astype(np.float32),
                   n.astype(np.float32), uv)


class Texture:
    """An RGB texture, float32 in [0, 1] (linear), sampled bilinearly with wrapping.

    Parameters
    ----------
    pixels : (H, W) or (H, W, C) array
        Integer images are scaled by their maximum value; only the first three channels count.
    """

    def __init__(self, pixels: np.ndarray):
        p = np.asarray(pixels)
        if p.ndim == 2:
            p = p[..., None]
        if p.ndim != 3 or p.shape[0] < 1 or p.shape[1] < 1:
            raise ValueError(f"a texture is (H, W) or (H, W, C), got {p.shape}")
        if p.dtype.kind in "ui":
            p = p / np.iinfo(p.dtype).max
        p = np.asarray(p, np.float32)
        self.pixels = np.repeat(p, 3, axis=2) if p.shape[2] == 1 else p[..., :3]

    @classmethod
    def read(cls, path) -> "Texture":
        """Any image file OpenImageIO reads."""
        from .image import read_image

        return cls(read_image(path))

    def sample(self, uv: np.ndarray, nearest: bool = False) -> np.ndarray:
        """(K, 3) colours at uv (K, 2) (see the module text for the convention)."""
        h, w, _ = self.pixels.shape
        uv = np.asarray(uv, np.float64)
        x = uv[:, 0] * w - 0.5
        y = (1 - uv[:, 1]) * h - 0.5
        if nearest:
            return self.pixels[np.round(y).astype(int) % h, np.round(x).astype(int) % w]
        x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
        fx, fy = (x - x0)[:, None], (y - y0)[:, None]
        p = self.pixels
        c00, c10 = p[y0 % h, x0 % w], p[y0 % h, (x0 + 1) % w]
        c01, c11 = p[(y0 + 1) % h, x0 % w], p[(y0 + 1) % h, (x0 + 1) % w]
        return ((1 - fy) * ((1 - fx) * c00 + fx * c10) + fy * ((1 - fx) * c01 + fx * c11)).astype(np.float32)


def shade(mesh: Mesh, hits: Hits, rays: Rays, mode: str = "barycentric",
          texture: Texture | None = None, background=(0.0, 0.0, 0.0)) -> np.ndarray:
    """(N, 3) float32 linear RGB per ray in one of :data:`MODES`: ``"barycentric"`` (article
    7's picture: w, u, v as red, green, blue), ``"normal"``, ``"uv"``, ``"textured"`` (texture
    times a diffuse sun; white without a texture or uv)."""
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    rgb = np.empty((len(rays), 3), np.float32)
    rgb[:] = background
    s = surface(mesh, hits, rays)
    if mode == "barycentric":
        rgb[s.ray] = s.barycentric
    elif mode == "normal":
        rgb[s.ray] = 0.5 * (s.normal + 1)
    elif mode == "uv":
        if s.uv is None:
            raise ValueError(f"{mesh.name} has no uv coordinates")
        rgb[s.ray, :2], rgb[s.ray, 2] = np.mod(s.uv, 1), 0
    else:
        albedo = (texture.sample(s.uv) if texture is not None and s.uv is not None
                  else np.ones((len(s.ray), 3), np.float32))
        rgb[s.ray] = albedo * (0.15 + 0.85 * np.maximum(s.normal @ SUN, 0))[:, None]
    return rgb


def write_images(rgb: np.ndarray, path_stem: str) -> tuple[str, str]:
    """Write an (H, W, 3) float32 buffer as ``STEM.exr`` (float, linear) and ``STEM.png``
    (8-bit sRGB) with OpenImageIO; returns both paths."""
    import OpenImageIO as oiio

    from .image import write_png

    rgb = np.ascontiguousarray(rgb, np.float32)
    exr = f"{path_stem}.exr"
    out = oiio.ImageOutput.create(exr)
    if out is None:
        raise ValueError(f"{exr}: OpenImageIO cannot write it: {oiio.geterror()}")
    out.open(exr, oiio.ImageSpec(rgb.shape[1], rgb.shape[0], 3, "float"))
    out.write_image(rgb)
    out.close()
    png = f"{path_stem}.png"
    write_png(png, rgb)
    return exr, png
