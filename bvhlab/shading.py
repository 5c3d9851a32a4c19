"""Stage 7 (article 7): the shaded scene, and what a shader rebuilds from the hit record.

**The scene** (:class:`Scene`, the one scene model of stages 7 and 8): instances (stage 5) under
a TLAS (stage 6), a material per instance (an albedo, optionally times a :class:`Texture`; a
mirror reflectivity and an index of refraction, read by stage 8), point lights (stage 8), and an
environment (a procedural sky, or an equirectangular image) for rays that leave the scene.
:mod:`bvhlab.whitted` renders the same object; the built-in ones are in :mod:`bvhlab.scenes`.

**Surface reconstruction** (:func:`surface_at`, :func:`surface`): from ``t``, ``u``, ``v`` and
the (instance, primitive) ids of article 7's 16-byte hit record, and the mesh's ``TriEx`` data
(64 bytes a triangle, kept apart from the 48-byte ``Tri`` that intersection reads): the hit point
``origin + t * direction``, the barycentrics ``(w, u, v)`` with ``w = 1 - u - v`` (the weights of
vertex 0, 1, 2), the interpolated normal (the face normal where the mesh has none) taken to the
world by the instance's inverse transpose (:func:`transform_normals`), and the interpolated uv.

**Shading** (:func:`albedo_at`, :func:`shade`, :func:`shade_scene`): the texel (textures are read
with OpenImageIO and sampled bilinearly with wrapping) and the debug and diffuse modes of
:data:`MODES`. Images are written by :mod:`bvhlab.core.image`.

uv convention (the OBJ and trimesh one): ``u`` runs left to right, ``v`` bottom to top, so
uv (0, 0) is the bottom-left corner of the image: pixel row ``(1 - v) * height``.
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import KW_ONLY, dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from bvhlab.binned import build as build_blas
from bvhlab.core.image import read_image
from bvhlab.core.instances import Instances
from bvhlab.core.mesh import Mesh
from bvhlab.core.rays import Hits, Rays, view_of
from bvhlab.tlas import TLAS
from bvhlab.tlas import build as build_tlas

MODES = ("barycentric", "normal", "uv", "textured")
#: Direction towards the light of the "textured" mode's diffuse shading.
SUN = np.array([0.4, 0.8, 0.45]) / np.linalg.norm([0.4, 0.8, 0.45])
#: The procedural sky: colour straight up, at the horizon, and straight down (linear RGB).
SKY_ZENITH = (0.22, 0.42, 0.85)
SKY_HORIZON = (0.85, 0.9, 1.0)
SKY_GROUND = (0.3, 0.27, 0.24)
#: ``Scene.environment`` of the procedural sky.
PROCEDURAL_SKY = -1
#: The rules :func:`transform_normals` knows.
NORMAL_RULES = ("inverse_transpose", "matrix")


@dataclass
class Surface:
    """Shading data of the hits of a batch of rays (rows for the rays that hit).

    Attributes
    ----------
    ray : (K,) int64
        Which ray each row belongs to.
    point : (K, 3) float
    barycentric : (K, 3) float
        Weights of vertex 0, 1, 2: ``(1 - u - v, u, v)``.
    normal : (K, 3) float
        Unit shading normal, interpolated from the vertex normals (the face normal without
        them), in world space, turned to face the ray.
    uv : (K, 2) float or None
        Interpolated uv; None when no hit mesh has uv.
    inst : (K,) int64
        Instance of each hit (0 for a single mesh).
    outward : (K, 3) float
        Unit geometric normal in world space, on the side the triangle's winding makes
        outside (counter-clockwise seen from outside), not turned to the ray: dielectrics
        tell entering from leaving by it.
    has_uv : (K,) bool
        Rows whose mesh has uv (their ``uv`` is meaningful).

    Floats are float32 or float64, as asked of :func:`surface_at`.
    """

    ray: np.ndarray
    point: np.ndarray
    barycentric: np.ndarray
    normal: np.ndarray
    uv: np.ndarray | None
    inst: np.ndarray | None = None
    outward: np.ndarray | None = None
    has_uv: np.ndarray | None = None


class Texture:
    """An RGB texture, float32 in [0, 1] (linear), sampled bilinearly with wrapping.

    Parameters
    ----------
    pixels : (H, W) or (H, W, C) array
        Integer images are scaled by their maximum value; only the first three channels count.
    srgb : bool
        The pixels are sRGB-encoded (8-bit photographs are): decode them to linear.
    """

    def __init__(self, pixels: np.ndarray, srgb: bool = False) -> None:
        p = np.asarray(pixels)
        if p.ndim == 2:
            p = p[..., None]
        if p.ndim != 3 or p.shape[0] < 1 or p.shape[1] < 1:
            raise ValueError(f"a texture is (H, W) or (H, W, C), got {p.shape}")
        if p.dtype.kind in "ui":
            p = p / np.iinfo(p.dtype).max
        elif p.dtype.kind != "f":
            raise ValueError(f"texture pixels must be numeric, got dtype {p.dtype}")
        p = np.asarray(p, np.float32)
        if not np.isfinite(p).all():
            raise ValueError("texture pixels hold NaN or inf")
        if srgb:
            p = np.where(p <= 0.04045, p / 12.92, ((p + 0.055) / 1.055) ** 2.4).astype(np.float32)
        self.pixels = np.ascontiguousarray(
            np.repeat(p, 3, axis=2) if p.shape[2] == 1 else p[..., :3]
        )

    @classmethod
    def read(cls, path: str | os.PathLike, srgb: bool | None = None) -> Texture:
        """Any image file OpenImageIO reads. ``srgb`` defaults to True for 8-bit files."""
        pixels, bits = read_image(path, with_bits=True)
        return cls(pixels, srgb=bits <= 8 if srgb is None else srgb)

    @property
    def shape(self) -> tuple[int, int]:
        """(H, W)."""
        return self.pixels.shape[:2]

    def sample(self, uv: np.ndarray, nearest: bool = False) -> np.ndarray:
        """(K, 3) float32 colours at uv (K, 2) (see the module text for the convention)."""
        h, w, _ = self.pixels.shape
        uv = np.asarray(uv, np.float64)
        x = uv[:, 0] * w - 0.5
        y = (1 - uv[:, 1]) * h - 0.5
        if nearest:
            return self.pixels[np.round(y).astype(int) % h, np.round(x).astype(int) % w]
        x0, y0 = np.floor(x).astype(np.int64), np.floor(y).astype(np.int64)
        fx, fy = (x - x0)[:, None], (y - y0)[:, None]
        p = self.pixels
        c00, c10 = p[y0 % h, x0 % w], p[y0 % h, (x0 + 1) % w]
        c01, c11 = p[(y0 + 1) % h, x0 % w], p[(y0 + 1) % h, (x0 + 1) % w]
        return ((1 - fy) * ((1 - fx) * c00 + fx * c10) + fy * ((1 - fx) * c01 + fx * c11)).astype(
            np.float32
        )


def sky(directions: np.ndarray) -> np.ndarray:
    """(N, 3) float32 procedural sky colour for (N, 3) directions (any length): ground below the
    horizon, blending to the zenith colour with the square root of the height."""
    d = np.asarray(directions, np.float64)
    y = d[:, 1] / np.maximum(np.linalg.norm(d, axis=1), 1e-300)
    top = np.where(y >= 0, np.sqrt(np.abs(y)), 0.0)[:, None]
    bottom = np.where(y < 0, np.sqrt(np.abs(y)), 0.0)[:, None]
    horizon, zenith, ground = (np.array(c) for c in (SKY_HORIZON, SKY_ZENITH, SKY_GROUND))
    c = horizon + (zenith - horizon) * top + (ground - horizon) * bottom
    return c.astype(np.float32)


def equirect_uv(directions: np.ndarray) -> np.ndarray:
    """(N, 2) uv of (N, 3) directions in an equirectangular (latitude-longitude) map: u = 0.5
    looks down -z, u grows towards +x; v = 1 straight up (+y), 0 straight down."""
    d = np.asarray(directions, np.float64)
    d = d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-300)
    u = 0.5 + np.arctan2(d[:, 0], -d[:, 2]) / (2 * np.pi)
    v = 0.5 + np.arcsin(np.clip(d[:, 1], -1, 1)) / np.pi
    return np.stack([u, v], axis=1)


@dataclass(eq=False)
class Scene:
    """Instances under a TLAS with a material per instance, lights and an environment.

    The one scene of stages 7 and 8: :func:`shade_scene` reads the geometry, albedo, textures
    and environment; :func:`bvhlab.whitted.trace_paths` also the mirror, ior and lights.

    Parameters
    ----------
    tlas : bvhlab.tlas.TLAS
    albedo : (I, 3) float array
        Linear RGB reflectance per instance (multiplied by the texel where there is a texture);
        a (3,) colour is broadcast to all instances.
    texture : (I,) int array
        Index into ``textures`` per instance, -1 for none.
    textures : list of Texture
    environment : int
        Index into ``textures`` of an equirectangular environment map, or
        :data:`PROCEDURAL_SKY`.
    mirror : (I,) float array in [0, 1]
        Reflectivity per instance (1: a perfect mirror); stage 8.
    ior : (I,) float array
        Index of refraction per instance: 0 for opaque (``mirror`` applies), > 0 for a
        dielectric (``mirror`` ignored); stage 8.
    light_position : (L, 3) float array
    light_color : (L, 3) float array
        Point lights (linear RGB intensity, falling off as 1 / distance^2); stage 8.
    camera : dict
        A default view: ``eye``, ``target`` (3,) and ``fov`` (degrees).
    name : str

    Everything after ``textures`` is keyword-only.

    Attributes
    ----------
    tri_base : (B,) int64
        Where each BLAS's triangles start in the concatenated shading arrays below.
    corners : (P, 3, 3) float32
        Object-space corners of all BLAS triangles, BLAS after BLAS (by triangle id).
    corner_normals : (P, 3, 3) float32 or None
        ``TriEx`` normals per corner (zeros for a BLAS without normals; None when no BLAS
        has normals).
    corner_uv : (P, 3, 2) float32 or None
        ``TriEx`` uv per corner (likewise).
    has_normals, has_uv : (B,) bool
    """

    tlas: TLAS
    albedo: np.ndarray
    texture: np.ndarray | int = -1
    textures: list[Texture] = field(default_factory=list)
    _: KW_ONLY
    environment: int = PROCEDURAL_SKY
    mirror: np.ndarray | float = 0.0
    ior: np.ndarray | float = 0.0
    light_position: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    light_color: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    camera: dict = field(default_factory=dict)
    name: str = "scene"

    def __post_init__(self) -> None:
        n = len(self.tlas.instances)
        self.albedo = np.ascontiguousarray(
            np.broadcast_to(np.asarray(self.albedo, np.float32), (n, 3))
        )
        self.texture = np.ascontiguousarray(
            np.broadcast_to(np.asarray(self.texture), (n,)), np.int32
        )
        if not np.isfinite(self.albedo).all() or (self.albedo < 0).any():
            raise ValueError("albedo must be finite and non-negative")
        if not all(isinstance(t, Texture) for t in self.textures):
            raise ValueError("textures must be a list of bvhlab.shading.Texture")
        if (self.texture < -1).any() or (self.texture >= len(self.textures)).any():
            raise ValueError(f"texture ids must be -1 or index the {len(self.textures)} textures")
        if not -1 <= self.environment < len(self.textures):
            raise ValueError("environment must be -1 (procedural sky) or index the textures")
        self.mirror = np.ascontiguousarray(
            np.broadcast_to(np.asarray(self.mirror, np.float32), (n,))
        )
        self.ior = np.ascontiguousarray(np.broadcast_to(np.asarray(self.ior, np.float32), (n,)))
        if not ((self.mirror >= 0) & (self.mirror <= 1)).all():
            raise ValueError("mirror must be in [0, 1]")
        if not (np.isfinite(self.ior) & (self.ior >= 0)).all():
            raise ValueError("ior must be 0 (opaque) or positive")
        self.light_position = np.asarray(self.light_position, np.float32).reshape(-1, 3)
        self.light_color = np.asarray(self.light_color, np.float32).reshape(-1, 3)
        if len(self.light_position) != len(self.light_color):
            raise ValueError(
                f"{len(self.light_position)} light positions but "
                f"{len(self.light_color)} light colours"
            )
        if not (np.isfinite(self.light_position).all() and np.isfinite(self.light_color).all()):
            raise ValueError("lights hold NaN or inf")
        meshes = [b.mesh for b in self.tlas.instances.blas]
        counts = np.array([len(m) for m in meshes])
        self.tri_base = np.cumsum(counts) - counts
        self.corners = np.concatenate([m.corners for m in meshes])
        self.has_normals = np.array([m.normals is not None for m in meshes])
        self.has_uv = np.array([m.uv is not None for m in meshes])
        # per-corner shading data only where some BLAS has it (zeros for the others)
        self.corner_normals = self.corner_uv = None
        if self.has_normals.any():
            self.corner_normals = np.concatenate(
                [
                    np.stack([m.tri_ex[f"N{k}"] for k in range(3)], 1)
                    if m.normals is not None
                    else np.zeros((len(m), 3, 3), np.float32)
                    for m in meshes
                ]
            )
        if self.has_uv.any():
            self.corner_uv = np.concatenate(
                [
                    np.stack([m.tri_ex[f"uv{k}"] for k in range(3)], 1)
                    if m.uv is not None
                    else np.zeros((len(m), 3, 2), np.float32)
                    for m in meshes
                ]
            )

    @classmethod
    def of_mesh(
        cls,
        mesh: Mesh,
        albedo: ArrayLike = (0.8, 0.8, 0.8),
        texture: Texture | None = None,
        transform: np.ndarray | None = None,
        **options,
    ) -> Scene:
        """One mesh as a scene of one instance (``transform``: (4, 4), identity by default);
        ``options`` are the keyword-only fields."""
        instances = Instances.of(build_blas(mesh), np.eye(4) if transform is None else transform)
        textures = [texture] if texture is not None else []
        return cls(
            build_tlas(instances), albedo, 0 if texture is not None else -1, textures, **options
        )

    def lit(
        self, light_position: ArrayLike | None = None, light_color: ArrayLike | None = None
    ) -> Scene:
        """A copy with the given point lights (``(L, 3)`` each) in place of its own; by default
        one white light above and in front of the scene's box, three radii from its centre,
        bright enough to give about 0.9 irradiance at the centre."""
        if light_position is None:
            b = self.instances.world_bounds
            lo, hi = b[:, 0].min(0), b[:, 1].max(0)
            radius = max(0.5 * float(np.linalg.norm(hi - lo)), 1e-6)
            direction = np.array([0.5, 1.0, 0.7]) / np.linalg.norm([0.5, 1.0, 0.7])
            light_position = (lo + hi) / 2 + 3 * radius * direction
            light_color = (0.9 * (3 * radius) ** 2,) * 3
        elif light_color is None:
            raise ValueError("give light_color with light_position")
        return dataclasses.replace(self, light_position=light_position, light_color=light_color)

    @property
    def instances(self) -> Instances:
        return self.tlas.instances

    def triangle(self, inst: np.ndarray, prim: np.ndarray) -> np.ndarray:
        """Row in the concatenated shading arrays (``corners``, ...) of triangle ``prim`` of
        instance ``inst`` ((K,) int arrays each)."""
        return self.tri_base[self.instances.blas_id[inst]] + prim

    def background(self, directions: np.ndarray) -> np.ndarray:
        """(N, 3) float32 environment colour for (N, 3) directions."""
        if self.environment == PROCEDURAL_SKY:
            return sky(directions)
        return self.textures[self.environment].sample(equirect_uv(directions))

    def view(self) -> dict:
        """The scene's camera, or one looking at its box (as :meth:`Rays.looking_at`)."""
        if self.camera:
            return {"fov": 45.0, **self.camera}
        b = self.instances.world_bounds
        eye, target = view_of(np.stack([b[:, 0].min(0), b[:, 1].max(0)]))
        return {"eye": eye, "target": target, "fov": 45.0}

    def default_rays(self, width: int, height: int, *, spp: int = 1, seed: int = 0) -> Rays:
        """``spp * width * height`` camera rays of :meth:`view`; ray ``i`` belongs to pixel
        ``i % (width * height)``. One sample per pixel goes through the pixel centre; more are
        jittered uniformly within the pixel (one seeded generator: every backend gets the same
        rays)."""
        if spp < 1:
            raise ValueError(f"spp must be at least 1, got {spp}")
        v = self.view()
        rng = np.random.default_rng(seed)
        batches = [
            Rays.camera(
                v["eye"],
                v["target"],
                width,
                height,
                v["fov"],
                jitter=None if spp == 1 else rng.random((width * height, 2)),
            )
            for _ in range(spp)
        ]  # a loop over samples per pixel
        if spp == 1:
            return batches[0]
        return Rays(
            np.concatenate([r.origins for r in batches]),
            np.concatenate([r.directions for r in batches]),
        )


def transform_normals(
    normals: np.ndarray,
    matrix: np.ndarray,
    *,
    rule: str = "inverse_transpose",
    inverse: np.ndarray | None = None,
) -> np.ndarray:
    """Unit normals taken from object to world space by the object-to-world ``matrix``.

    A normal is not a point or a direction on the surface: under a transform ``M`` the tangents
    of a surface become ``M t``, and the vector that stays perpendicular to all of them is
    ``M^{-T} n`` (``(M^{-T} n) . (M t) = n . t = 0``). ``M n`` is the same only when ``M`` is a
    rotation times a uniform scale; under a non-uniform scale or a shear it tilts the normal.

    Parameters
    ----------
    normals : (K, 3) float32 or float64
    matrix : (3, 3), (4, 4), (K, 3, 3) or (K, 4, 4) float
        Object to world, one for all normals or one per normal; only the upper-left 3x3 counts
        (normals do not move).
    rule : {"inverse_transpose", "matrix"}
        ``"inverse_transpose"`` (right): ``n' = M^{-T} n``; ``"matrix"`` (wrong under
        non-uniform scale, for comparison): ``n' = M n``.
    inverse : array like ``matrix``, optional
        ``M^{-1}`` where it is known (instances keep theirs), to spare the inversion.

    Returns
    -------
    (K, 3) unit normals, in the dtype of ``normals``.
    """
    n = np.asarray(normals)
    if n.ndim != 2 or n.shape[1] != 3:
        raise ValueError(f"normals must be (K, 3), got {n.shape}")
    if n.dtype.kind != "f":
        n = n.astype(np.float64)
    if rule not in NORMAL_RULES:
        raise ValueError(f"rule must be one of {NORMAL_RULES}, got {rule!r}")
    m = np.asarray(matrix if rule == "matrix" or inverse is None else inverse)
    if m.shape[-2:] not in ((3, 3), (4, 4)) or m.ndim not in (2, 3):
        raise ValueError(f"matrix must be (3, 3), (4, 4) or one per normal, got {m.shape}")
    if m.ndim == 3 and len(m) != len(n):
        raise ValueError(f"{len(m)} matrices for {len(n)} normals")
    m = m[..., :3, :3].astype(n.dtype)
    if rule == "matrix":
        out = n @ m.T if m.ndim == 2 else np.einsum("nab,nb->na", m, n)
    else:
        inv = m if inverse is not None else np.linalg.inv(m)
        # the inverse transpose: n_world[a] = sum_b inverse[b, a] n[b]
        out = n @ inv if inv.ndim == 2 else np.einsum("nba,nb->na", inv, n)
    return _unit(out)


def surface_at(
    scene: Scene,
    hits: Hits,
    origins: np.ndarray,
    directions: np.ndarray,
    dtype: type = np.float32,
) -> Surface:
    """:class:`Surface` of the hits of rays ``origins + t * directions`` ((N, 3) each, any float
    type; the hit point is computed in ``dtype``) against ``scene``."""
    ray = np.flatnonzero(hits.hit)
    inst, prim = hits.inst[ray], hits.prim[ray]
    blas = scene.instances.blas_id[inst]
    g = scene.triangle(inst, prim)
    u, v = hits.u[ray].astype(dtype), hits.v[ray].astype(dtype)
    bary = np.stack([1 - u - v, u, v], axis=1)
    d = np.asarray(directions[ray], dtype)
    point = np.asarray(origins[ray], dtype) + hits.t[ray, None].astype(dtype) * d
    normal, outward, uv = _interpolate(
        bary,
        scene.corners[g].astype(dtype),
        None if scene.corner_normals is None else scene.corner_normals[g].astype(dtype),
        scene.has_normals[blas],
        None if scene.corner_uv is None else scene.corner_uv[g].astype(dtype),
        (scene.instances.transforms[inst], scene.instances.inverses[inst, :3, :3].astype(dtype)),
        d,
    )
    return Surface(ray, point, bary, normal, uv, inst, outward, scene.has_uv[blas])


def _interpolate(bary, corners, corner_normals, smooth, corner_uv, to_world, directions):
    """What :func:`surface_at` and :func:`surface` share, per hit: the unit shading normal
    (``corner_normals`` interpolated where ``smooth``, else the face normal) turned to face
    ``directions``, the unit outward face normal, and the interpolated uv (None without
    ``corner_uv``). ``to_world``: ``(transforms (K, 4, 4), inverses (K, 3, 3))`` of the hit
    instances, or None (object space is world space)."""
    face = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    n = face
    if corner_normals is not None:
        n = np.where(smooth[:, None], np.einsum("nk,nkc->nc", bary, corner_normals), face)
    if to_world is not None:
        matrix, inverse = to_world
        n = transform_normals(n, matrix, inverse=inverse)
        outward = transform_normals(face, matrix, inverse=inverse)
    else:
        n, outward = _unit(n), _unit(face)
    n *= np.where(np.einsum("ij,ij->i", n, directions) > 0, -1, 1).astype(n.dtype)[:, None]
    uv = None if corner_uv is None else np.einsum("nk,nkc->nc", bary, corner_uv)
    return n, outward, uv


def _unit(x: np.ndarray) -> np.ndarray:
    return x / np.maximum(np.linalg.norm(x, axis=1, keepdims=True), x.dtype.type(1e-30))


def albedo_at(scene: Scene, s: Surface) -> np.ndarray:
    """(K, 3) float32: each hit's albedo times its texel (where it has a texture and uv)."""
    out = scene.albedo[s.inst].copy()
    tex = scene.texture[s.inst]
    for k, texture in enumerate(scene.textures):  # a loop over distinct textures
        sel = (tex == k) & s.has_uv
        if sel.any():
            out[sel] *= texture.sample(s.uv[sel])
    return out


def surface(mesh: Mesh, hits: Hits, rays: Rays) -> Surface:
    """:class:`Surface` (float32; computed in float64) of ``hits`` of ``rays`` against a single
    ``mesh``."""
    ray = np.flatnonzero(hits.hit)
    prim = hits.prim[ray]
    u, v = hits.u[ray].astype(np.float64), hits.v[ray].astype(np.float64)
    bary = np.stack([1 - u - v, u, v], axis=1)
    point = rays.origins[ray] + hits.t[ray, None] * rays.directions[ray]
    ex = mesh.tri_ex

    def corner_data(field):
        return np.stack([ex[f"{field}{k}"][prim] for k in range(3)], axis=1)

    n, outward, uv = _interpolate(
        bary,
        mesh.corners[prim].astype(np.float64),
        corner_data("N") if mesh.normals is not None else None,
        np.ones(len(ray), bool),
        corner_data("uv") if mesh.uv is not None else None,
        None,
        rays.directions[ray],
    )
    return Surface(
        ray,
        point.astype(np.float32),
        bary.astype(np.float32),
        n.astype(np.float32),
        None if uv is None else uv.astype(np.float32),
        np.zeros(len(ray), np.int64),
        outward.astype(np.float32),
        np.full(len(ray), mesh.uv is not None),
    )


def shade(
    mesh: Mesh,
    hits: Hits,
    rays: Rays,
    mode: str = "barycentric",
    texture: Texture | None = None,
    background: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> np.ndarray:
    """(N, 3) float32 linear RGB per ray in one of :data:`MODES`: ``"barycentric"`` (article
    7's picture: w, u, v as red, green, blue), ``"normal"``, ``"uv"``, ``"textured"`` (texture
    times a diffuse sun; white without a texture or uv)."""
    return _shade_modes(
        surface(mesh, hits, rays),
        len(rays),
        mode,
        background,
        mesh.name,
        lambda s: (
            texture.sample(s.uv)
            if texture is not None and s.uv is not None
            else np.ones((len(s.ray), 3), np.float32)
        ),
    )


def shade_scene(scene: Scene, hits: Hits, rays: Rays, mode: str = "textured") -> np.ndarray:
    """(N, 3) float32 linear RGB per ray of a :class:`Scene` in one of :data:`MODES`; rays that
    miss show the environment."""
    s = surface_at(scene, hits, rays.origins, rays.directions)
    rgb = _shade_modes(
        s, len(rays), mode, (0.0, 0.0, 0.0), scene.name, lambda s: albedo_at(scene, s)
    )
    miss = ~hits.hit
    rgb[miss] = scene.background(rays.directions[miss])
    return rgb


def _shade_modes(s: Surface, n: int, mode: str, background, name: str, albedo) -> np.ndarray:
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    rgb = np.empty((n, 3), np.float32)
    rgb[:] = background
    if mode == "barycentric":
        rgb[s.ray] = s.barycentric
    elif mode == "normal":
        rgb[s.ray] = 0.5 * (s.normal + 1)
    elif mode == "uv":
        if s.uv is None:
            raise ValueError(f"{name} has no uv coordinates")
        rgb[s.ray, :2], rgb[s.ray, 2] = np.mod(s.uv, 1), 0
    else:
        rgb[s.ray] = albedo(s) * (0.15 + 0.85 * np.maximum(s.normal @ SUN, 0))[:, None]
    return rgb
