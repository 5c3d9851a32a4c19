"""Stage 8 (article 8): Whitted-style ray tracing over a shaded, instanced scene.

Each primary ray starts a path; at every hit:

* **diffuse** surfaces (``mirror < 1``) add ``(1 - mirror) * albedo * (AMBIENT + direct)``, where
  ``direct`` sums, over the point lights, ``colour * max(n . l, 0) / distance^2`` for each light
  that a shadow ray (any-hit traversal, ``t_max`` short of the light) finds unblocked;
* **mirrors** (``mirror > 0``) continue along the reflected direction with weight ``mirror``;
* **dielectrics** (``ior > 0``: glass, no direct light) split into a reflected ray with Schlick's
  Fresnel weight ``F`` and a refracted one with ``(1 - F) * albedo`` (Snell's law; total internal
  reflection sends everything into the reflection). Entering or leaving is told by the
  geometric outward normal (the triangle winding), so a dielectric must be a closed mesh;
* a ray that leaves the scene adds the environment (procedural sky or equirectangular map).

A path ends after ``depth`` reflections or refractions (``depth = 0``: primary rays and shadows
only). Glass casts an opaque shadow, as in Whitted's paper.

**Self-intersection.** A new ray starts at the hit point moved off the surface along the
geometric normal (outwards for reflections and shadows, inwards for refraction) by
``offset = OFFSET_RELATIVE * max(max_i |p_i|, OFFSET_FLOOR)``: float32 keeps about 24 bits of a
coordinate, so the error of a reconstructed hit point ``o + t d`` grows with the point's
magnitude, and a fixed offset that works near the origin fails a thousand units away
(``bvhlab bench whitted-error`` measures it). Traversal's ``T_MIN`` still applies on top.

**Precision.** ``dtype=np.float32`` does everything in float32, as the kernels do;
``np.float64`` recomputes ``t, u, v`` of the triangle the (float32) traversal found in float64
and shades in float64: the reference render.

Backends: ``"numpy"`` (this module: a wavefront, one array operation per bounce for all rays;
the readable reference) and ``"warp-cpu"`` / ``"warp-cuda"`` (:mod:`bvhlab.kernels.whitted`, a
thread per primary ray walking its path depth first with a small stack of pending rays; the
same formulas). Images are rendered in tiles with a progress bar; the jitter of the primary rays
comes from one seeded generator, so every backend sees the same rays.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from bvhlab import shading
from bvhlab.core.parallel import map_threads
from bvhlab.core.rays import Hits, Rays
from bvhlab.trace import BACKENDS, trace

#: Largest path depth (reflections + refractions); the kernel's pending-ray stack holds this.
MAX_DEPTH = 8
#: Ambient light added to every diffuse hit (linear RGB), so unlit sides are not black.
AMBIENT = np.float32(0.08)
#: Self-intersection offset relative to the hit point's largest coordinate (2^-18: 32 to 64 ulps
#: of float32 at that magnitude; the smallest power of two without self-hits in
#: ``bvhlab bench whitted-error``): see the module text.
OFFSET_RELATIVE = 2.0**-18
#: Magnitudes below this count as this, so points near the origin still move off the surface.
OFFSET_FLOOR = 1.0
#: Shadow rays stop this fraction short of the light.
SHADOW_SHORTEN = 1e-4
#: Pixels per side of a render tile: small for warp-cpu (tiles spread over the cores), larger for
#: numpy (each tile is one wavefront; bigger ones amortise numpy's per-call cost).
TILE = {"warp-cpu": 64, "numpy": 256}


@dataclass(eq=False)
class Scene:
    """A :class:`bvhlab.shading.Scene` with Whitted materials and point lights (stage 8).

    Parameters
    ----------
    shaded : bvhlab.shading.Scene
    mirror : (I,) float array in [0, 1]
        Reflectivity per instance (1: a perfect mirror).
    ior : (I,) float array
        Index of refraction per instance; 0 for an opaque one (``mirror`` then ignored).
    light_position : (L, 3) float array
    light_color : (L, 3) float array
        Intensity (linear RGB); the light falls off as 1 / distance^2.
    """

    shaded: shading.Scene
    mirror: np.ndarray
    ior: np.ndarray
    light_position: np.ndarray
    light_color: np.ndarray

    def __post_init__(self):
        n = len(self.shaded.instances)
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

    @property
    def name(self) -> str:
        return self.shaded.name

    @classmethod
    def lit(cls, shaded: shading.Scene, light_position=None, light_color=None):
        """A shading scene with opaque diffuse materials and one white light; by default above
        and in front of the scene's box, three radii from its centre, bright enough to give
        about 0.9 irradiance at the centre."""
        if light_position is None:
            b = shaded.instances.world_bounds
            lo, hi = b[:, 0].min(0), b[:, 1].max(0)
            radius = max(0.5 * float(np.linalg.norm(hi - lo)), 1e-6)
            direction = np.array([0.5, 1.0, 0.7]) / np.linalg.norm([0.5, 1.0, 0.7])
            light_position = (lo + hi) / 2 + 3 * radius * direction
            light_color = (0.9 * (3 * radius) ** 2,) * 3
        elif light_color is None:
            raise ValueError("give light_color with light_position")
        return cls(shaded, 0.0, 0.0, light_position, light_color)


def quad(corner, edge1, edge2, repeat=(1.0, 1.0)):
    """Two triangles spanning ``corner + a * edge1 + b * edge2`` (a, b in [0, 1]), with uv
    ``(a * repeat[0], b * repeat[1])`` and the normal ``edge1 x edge2``."""
    from bvhlab.core.mesh import Mesh

    c, e1, e2 = (np.asarray(x, np.float64) for x in (corner, edge1, edge2))
    points = np.stack([c, c + e1, c + e1 + e2, c + e2])
    uv = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], np.float64) * repeat
    n = np.cross(e1, e2)
    return Mesh(
        points,
        [[0, 1, 2], [0, 2, 3]],
        uv=uv,
        normals=np.tile(n / np.linalg.norm(n), (4, 1)),
        name="quad",
    )


def box(size) -> object:
    """An axis-aligned box centred on the origin, ``size`` (3,), outward winding, flat."""
    from bvhlab.core.mesh import Mesh

    h = np.asarray(size, np.float64) / 2
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * h
    faces = [
        [0, 1, 3],
        [0, 3, 2],
        [4, 6, 7],
        [4, 7, 5],
        [0, 4, 5],
        [0, 5, 1],
        [2, 3, 7],
        [2, 7, 6],
        [0, 2, 6],
        [0, 6, 4],
        [1, 5, 7],
        [1, 7, 3],
    ]
    return Mesh(corners, faces, name="box")


def smooth_sphere(n: int = 1280):
    """A closed unit geodesic sphere of about ``n`` triangles with smooth (radial) normals."""
    from bvhlab.core.mesh import Mesh
    from bvhlab.core.shapes import geodesic_sphere

    s = geodesic_sphere(n)
    return Mesh(s.vertices, s.faces, normals=s.vertices, name="sphere")


def whitted_scene(far: float = 0.0) -> Scene:
    """The built-in Whitted scene: a brick floor, a mirror, a glass sphere, the textured torus
    and two lights under the procedural sky. ``far`` moves all of it (camera and lights too)
    along x, for the self-intersection study."""
    from bvhlab import tlas as _tlas
    from bvhlab.binned import build
    from bvhlab.core.instances import Instances, rotation, scaling, translation

    blas = [
        build(quad((-6, 0, 6), (12, 0, 0), (0, 0, -12), repeat=(6, 6))),  # floor, normal +y
        build(box((3.2, 2.4, 0.12))),
        build(smooth_sphere()),
        build(shading.torus()),
    ]
    move = translation([far, 0, 0])
    transforms = np.stack(
        [
            move,
            move @ translation([0.4, 1.25, -2.2]) @ rotation([0, 1, 0], -0.35),
            move @ translation([0.5, 0.9, 0.9]) @ scaling(0.9),
            move @ translation([-1.6, 0.55, 0.1]) @ rotation([1, 0, 0], 1.1) @ scaling(0.75),
            move @ translation([2.4, 0.7, 0.3]) @ scaling(0.7),
        ]
    )
    top = _tlas.build(Instances(blas, np.array([0, 1, 2, 3, 2]), transforms))
    albedo = [
        (0.95, 0.8, 0.65),
        (0.95, 0.95, 0.95),
        (0.95, 0.97, 1.0),
        (0.55, 0.9, 0.45),
        (0.9, 0.25, 0.2),
    ]
    shaded = shading.Scene(
        top,
        albedo,
        [0, -1, -1, 1, -1],
        [shading.skimage_texture("brick"), shading.skimage_texture("grass")],
        name="whitted" if not far else f"whitted+{far:g}",
        camera={"eye": (far + 0.8, 2.6, 6.2), "target": (far + 0.2, 0.9, -0.4), "fov": 48.0},
    )
    return Scene(
        shaded,
        mirror=[0.0, 0.9, 0.0, 0.0, 0.35],
        ior=[0.0, 0.0, 1.5, 0.0, 0.0],
        light_position=[(far - 3.0, 6.0, 4.0), (far + 4.0, 5.0, 2.0)],
        light_color=[(30.0, 28.0, 25.0), (14.0, 16.0, 20.0)],
    )


SCENES = {
    "whitted": whitted_scene,
    "globe": lambda: Scene.lit(shading.globe(), (3.0, 5.0, 6.0), (50.0, 50.0, 50.0)),
    "article7": lambda: Scene.lit(shading.article7(), (2.0, 14.0, 10.0), (260.0, 260.0, 250.0)),
}


def load_scene(name: str) -> Scene:
    """A built-in scene by name (:data:`SCENES`); ``"whitted+1000"`` is the Whitted scene moved
    1000 units along x."""
    base, _, far = name.partition("+")
    if base not in SCENES or (far and base != "whitted"):
        raise ValueError(f"unknown scene {name!r}; built-in: {', '.join(SCENES)} (and whitted+D)")
    try:
        return whitted_scene(float(far)) if far else SCENES[base]()
    except ValueError as err:
        if far and "could not convert" in str(err):
            raise ValueError(f"{name!r}: the distance after '+' must be a number") from None
        raise


def primary_rays(scene: Scene, width: int, height: int, spp: int = 1, seed: int = 0) -> Rays:
    """``spp * width * height`` camera rays of the scene's camera; ray ``i`` belongs to pixel
    ``i % (width * height)``. One sample per pixel goes through the pixel centre; more are
    jittered uniformly within the pixel (one seeded generator: every backend gets these rays)."""
    if spp < 1:
        raise ValueError(f"spp must be at least 1, got {spp}")
    cam = scene.shaded.view()
    rng = np.random.default_rng(seed)
    batches = [
        Rays.camera(
            cam["eye"],
            cam["target"],
            width,
            height,
            cam["fov"],
            jitter=None if spp == 1 else rng.random((width * height, 2)),
        )
        for _ in range(spp)
    ]  # a loop over samples per pixel
    return Rays(
        np.concatenate([r.origins for r in batches]),
        np.concatenate([r.directions for r in batches]),
    )


def offset_parameters(offset) -> tuple[float, float]:
    """``(relative, absolute)`` of an ``offset`` argument: ``"scaled"`` (the default rule of the
    module text), a number (a fixed world distance), ``0`` (none: ``T_MIN`` alone), or a
    ``(relative, absolute)`` pair (offset ``relative * max(|p|_inf, OFFSET_FLOOR) + absolute``)."""
    if isinstance(offset, tuple):
        if len(offset) != 2 or not all(np.isfinite(x) and x >= 0 for x in offset):
            raise ValueError(f"an offset pair is (relative, absolute) >= 0, got {offset!r}")
        return float(offset[0]), float(offset[1])
    if isinstance(offset, str):
        if offset != "scaled":
            raise ValueError(f"offset must be 'scaled' or a distance, got {offset!r}")
        return OFFSET_RELATIVE, 0.0
    value = float(offset)
    if not (np.isfinite(value) and value >= 0):
        raise ValueError(f"an offset distance must be finite and >= 0, got {offset!r}")
    return 0.0, value


def offset_distance(points: np.ndarray, relative: float, absolute: float) -> np.ndarray:
    """(K,) offsets for (K, 3) points (see :func:`offset_parameters`)."""
    dtype = points.dtype.type
    magnitude = np.maximum(np.abs(points).max(axis=1), dtype(OFFSET_FLOOR))
    return dtype(relative) * magnitude + dtype(absolute)


def _closest(scene: Scene, origins, directions, t_max=None, any_hit=False) -> Hits:
    return trace(scene.shaded.tlas, Rays(origins, directions, t_max), any_hit=any_hit)


def _dot(a, b):
    return np.einsum("ij,ij->i", a, b)


def _refine(scene: Scene, hits: Hits, origins, directions) -> Hits:
    """The hits with t, u, v recomputed in float64 for the triangle traversal found; where the
    float64 test misses (a grazing or edge hit) the float32 values stay. The record's float32
    fields cannot hold the result, so it is returned as float64 arrays in a Hits-like view."""
    from bvhlab.traverse import intersect_triangles

    ray = np.flatnonzero(hits.hit)
    inst, prim = hits.inst[ray], hits.prim[ray]
    inv = scene.shaded.instances.inverses[inst]
    o = np.einsum("nab,nb->na", inv[:, :3, :3], origins[ray]) + inv[:, :3, 3]
    d = np.einsum("nab,nb->na", inv[:, :3, :3], directions[ray])
    c = scene.shaded.corners[scene.shaded.triangle(inst, prim)].astype(np.float64)
    t, u, v = intersect_triangles(o, d, c[:, 0], c[:, 1], c[:, 2], dtype=np.float64)
    ok = np.isfinite(t)
    out = _Hits64(hits)
    out.t[ray[ok]], out.u[ray[ok]], out.v[ray[ok]] = t[ok], u[ok], v[ok]
    return out


class _Hits64:
    """A :class:`Hits` with float64 ``t``, ``u``, ``v`` (what :func:`shading.surface_at` reads)."""

    def __init__(self, hits: Hits):
        self.t = hits.t.astype(np.float64)
        self.u = hits.u.astype(np.float64)
        self.v = hits.v.astype(np.float64)
        self.hit, self.inst, self.prim = hits.hit, hits.inst, hits.prim


def trace_paths(
    scene: Scene,
    rays: Rays,
    depth: int = 4,
    dtype=np.float32,
    offset="scaled",
    stats: dict | None = None,
):
    """The numpy reference: the colour of every ray's Whitted path.

    Parameters
    ----------
    scene : Scene
    rays : Rays
        Primary rays, (N,).
    depth : int
        Reflections and refractions a path may take, 0..:data:`MAX_DEPTH`.
    dtype : np.float32 or np.float64
        Precision of hit points and shading (see the module text).
    offset : "scaled" or float
        Self-intersection offset (:func:`offset_parameters`).
    stats : dict, optional
        Adds ``"self_hits"``: secondary and shadow rays whose hit is the triangle they start on
        (a ray leaving a flat triangle cannot meet it again, so each is self-intersection).

    Returns
    -------
    colour : (N, 3) float32
        Linear RGB.
    rays_cast : int
        Every ray traced: primary, reflected, refracted and shadow rays.
    """
    if not 0 <= depth <= MAX_DEPTH:
        raise ValueError(f"depth must be 0..{MAX_DEPTH}, got {depth}")
    if dtype not in (np.float32, np.float64):
        raise ValueError(f"dtype must be np.float32 or np.float64, got {dtype}")
    relative, absolute = offset_parameters(offset)
    sh = scene.shaded
    one = dtype(1)
    n = len(rays)
    colour = np.zeros((n, 3), dtype)
    pixel = np.arange(n)
    o, d = rays.origins.astype(dtype), rays.directions.astype(dtype)
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    weight = np.ones((n, 3), dtype)
    source = np.full(n, -1, np.int64)  # the (instance, triangle) a ray leaves, as one key
    self_hits = 0
    cast = 0
    for level in range(depth + 1):  # a loop over bounces
        if not len(pixel):
            break
        hits = _closest(scene, o, d)
        cast += len(pixel)
        if dtype == np.float64:
            hits = _refine(scene, hits, o, d)
        miss = ~hits.hit
        key = _key(scene, hits)
        self_hits += int(((key == source) & (source >= 0)).sum())
        _add(colour, pixel[miss], weight[miss] * sh.background(d[miss]))
        s = shading.surface_at(sh, hits, o, d, dtype)
        k = s.ray
        albedo = shading.albedo_at(sh, s).astype(dtype)
        w, dk, p = weight[k], d[k], s.point
        front = _dot(s.outward, dk) < 0
        facing = np.where(front[:, None], s.outward, -s.outward)  # geometric, towards the ray
        eps = offset_distance(p, relative, absolute)[:, None]
        above, below = p + eps * facing, p - eps * facing
        glass = scene.ior[s.inst] > 0
        mirror = np.where(glass, 0, scene.mirror[s.inst]).astype(dtype)

        # diffuse part: ambient plus the lights a shadow ray reaches
        opaque = np.flatnonzero(~glass)
        light = np.full((len(k), 3), AMBIENT, dtype)
        if len(scene.light_position) and len(opaque):
            lp = scene.light_position.astype(dtype)
            pair_hit = np.repeat(opaque, len(lp))
            pair_light = np.tile(np.arange(len(lp)), len(opaque))
            to_light = lp[pair_light] - above[pair_hit]
            dist2 = _dot(to_light, to_light)
            cos = _dot(s.normal[pair_hit], to_light) / np.sqrt(dist2)
            lit = np.flatnonzero(cos > 0)
            if len(lit):
                pr = pair_hit[lit]
                shadow = _closest(
                    scene, above[pr], to_light[lit], np.float32(1 - SHADOW_SHORTEN), any_hit=True
                )
                blocked = shadow.hit
                self_hits += int((_key(scene, shadow) == key[k[pr]]).sum())
                cast += len(lit)
                free = lit[~blocked]
                contrib = (
                    scene.light_color[pair_light[free]].astype(dtype)
                    * (cos[free] / dist2[free])[:, None]
                )
                np.add.at(light, pair_hit[free], contrib)
        _add(colour, pixel[k], w * ((one - mirror)[:, None] * albedo * light) * (~glass)[:, None])
        if level == depth:
            break

        # the rays to follow: mirror reflections, and glass reflection + refraction
        cos_i = -_dot(dk, s.normal)  # >= 0: the shading normal faces the ray
        reflected = dk + 2 * cos_i[:, None] * s.normal
        ior = scene.ior[s.inst].astype(dtype)
        eta = np.where(front, one / np.where(glass, ior, one), ior)
        k2 = one - eta * eta * (one - cos_i * cos_i)
        total = glass & (k2 < 0)
        cos_t = np.sqrt(np.maximum(k2, 0))
        refracted = eta[:, None] * dk + (eta * cos_i - cos_t)[:, None] * s.normal
        r0 = ((ior - one) / (ior + one)) ** 2
        c = np.where(front, cos_i, cos_t)
        fresnel = np.where(total, one, r0 + (one - r0) * (one - c) ** 5)
        reflect_w = np.where(glass[:, None], fresnel[:, None], mirror[:, None]) * w
        refract_w = ((one - fresnel)[:, None] * albedo) * w
        go_r = np.flatnonzero(glass | (mirror > 0))
        go_t = np.flatnonzero(glass & ~total)
        pixel = np.concatenate([pixel[k[go_r]], pixel[k[go_t]]])
        o = np.concatenate([above[go_r], below[go_t]])
        d = np.concatenate([reflected[go_r], refracted[go_t]])
        d = d / np.linalg.norm(d, axis=1, keepdims=True)
        weight = np.concatenate([reflect_w[go_r], refract_w[go_t]])
        source = np.concatenate([key[k[go_r]], key[k[go_t]]])
    if stats is not None:
        stats["self_hits"] = stats.get("self_hits", 0) + self_hits
    return colour.astype(np.float32), cast


def _key(scene: Scene, hits) -> np.ndarray:
    """(N,) int64 one number per (instance, triangle) hit, -2 on a miss."""
    g = scene.shaded.triangle(np.maximum(hits.inst, 0), hits.prim)
    return np.where(hits.hit, hits.inst * len(scene.shaded.corners) + g, -2)


def _add(colour, pixel, values) -> None:
    for c in range(3):  # a loop over colour channels
        colour[:, c] += np.bincount(pixel, weights=values[:, c], minlength=len(colour)).astype(
            colour.dtype
        )


def tiles(width: int, height: int, tile: int = 64):
    """(row0, row1, col0, col1) of the tiles covering the image, row by row."""
    return [
        (r, min(r + tile, height), c, min(c + tile, width))
        for r in range(0, height, tile)
        for c in range(0, width, tile)
    ]  # a loop over tiles


@dataclass
class Render:
    """A rendered image and how it was made.

    Attributes
    ----------
    image : (H, W, 3) float32
        Linear RGB (the mean over the samples of each pixel).
    seconds : float
        Rendering time (primary rays to image, without building the scene).
    rays_cast : int
        Every ray traced (primary, secondary, shadow).
    backend : str
    """

    image: np.ndarray
    seconds: float
    rays_cast: int
    backend: str

    @property
    def mrays_per_s(self) -> float:
        return self.rays_cast / max(self.seconds, 1e-12) / 1e6


def render(
    scene: Scene | str,
    width: int = 320,
    height: int = 240,
    spp: int = 1,
    depth: int = 4,
    backend: str = "numpy",
    dtype=np.float32,
    offset="scaled",
    seed: int = 0,
    progress: bool = True,
    tile: int | None = None,
    stats: dict | None = None,
) -> Render:
    """Render ``scene`` (a :class:`Scene` or a built-in name) with Whitted ray tracing.

    The image is cut into ``tile`` x ``tile`` tiles (default :data:`TILE`): the numpy backend
    renders them one after another, warp-cpu on a thread per core, warp-cuda the whole frame in
    one launch. ``dtype`` and ``stats`` apply to the numpy backend only (the kernels are
    float32). See :func:`trace_paths`.
    """
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; choose from {', '.join(BACKENDS)}")
    if width < 1 or height < 1:
        raise ValueError(f"image size must be positive, got {width}x{height}")
    if backend != "numpy" and dtype != np.float32:
        raise ValueError(
            "the warp kernels shade in float32; dtype=np.float64 needs backend='numpy'"
        )
    if isinstance(scene, str):
        scene = load_scene(scene)
    rays = primary_rays(scene, width, height, spp, seed)
    if backend != "numpy":
        from bvhlab.backends.warp_render import prepare

        prepare(scene, backend)  # compile (or load from the cache) and upload, outside the timing
    start = time.perf_counter()
    if backend == "warp-cuda":
        from bvhlab.backends.warp_render import trace_paths_warp

        colour, cast = trace_paths_warp(scene, rays, depth, offset, backend)
    else:
        colour = np.zeros((len(rays), 3), np.float32)
        sample_index = np.arange(len(rays)).reshape(spp, height, width)
        parts = tiles(width, height, tile or TILE[backend])
        bar = _progress(len(parts), progress, f"{scene.name} {width}x{height} {backend}")

        def run(part):
            r0, r1, c0, c1 = part
            index = sample_index[:, r0:r1, c0:c1].reshape(-1)
            if backend == "numpy":
                colour[index], n = trace_paths(scene, rays[index], depth, dtype, offset, stats)
            else:
                from bvhlab.backends.warp_render import trace_paths_warp

                colour[index], n = trace_paths_warp(scene, rays[index], depth, offset, backend)
            bar.update(1)
            return n

        # warp-cpu: a tile per thread, one thread per core; numpy: one tile after another
        cast = sum(map_threads(run, parts, None if backend == "warp-cpu" else 1))
        bar.close()
    # the frame buffer: a float32 RGB accumulator over the samples of each pixel
    image = np.zeros((height, width, 3), np.float32)
    for sample in colour.reshape(spp, height, width, 3):  # a loop over samples per pixel
        image += sample
    image /= np.float32(spp)
    seconds = time.perf_counter() - start
    return Render(image, seconds, int(cast), backend)


def _progress(total: int, enabled: bool, label: str):
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=label, unit="tile", disable=not enabled, leave=False)
