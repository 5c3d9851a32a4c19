"""Reference solutions of notebook 8's Whitted cells (kept apart from ``solutions.py``): the
direct light with shadow rays, the reflection loop, and the accumulator's running mean."""

from __future__ import annotations

import numpy as np

from bvhlab import tlas, whitted
from bvhlab.core.rays import Rays
from bvhlab.shading import albedo_at, surface_at


def direct_light(scene, points, normals, facing):
    """(K, 3) float32 light reaching each point from the scene's point lights.

    For every light: a shadow ray from the point, moved off the surface along ``facing`` (the
    geometric normal on the side the ray came from) as bvhlab's renderer does, towards the light
    with the unnormalised direction ``light - start``, so that the light sits at ``t = 1``; the
    ray's interval ends just short of it (``t_max = 1 - SHADOW_SHORTEN``), so that nothing
    beyond the light can block it. Where it is unblocked and the surface faces the light, the
    light adds ``colour * cos / distance^2``.
    """
    start, _ = whitted.offset_points(points, facing, whitted.OFFSET_RELATIVE, 0.0)
    light = np.zeros(points.shape, np.float32)
    t_max = np.float32(1 - whitted.SHADOW_SHORTEN)
    for position, colour in zip(scene.light_position, scene.light_color):  # a loop over lights
        to_light = (position.astype(np.float32) - start).astype(np.float32)
        dist2 = (to_light * to_light).sum(axis=1)
        cos = (normals * to_light).sum(axis=1) / np.sqrt(dist2)
        shadow = tlas.intersect(scene.tlas, Rays(start, to_light, t_max=t_max), any_hit=True)
        lit = (cos > 0) & ~shadow.hit
        light[lit] += colour.astype(np.float32) * (cos[lit] / dist2[lit])[:, None]
    return light


def whitted_loop(scene, rays, depth, light=direct_light):
    """(N, 3) float32 linear colour of each ray's Whitted path over mirrors and diffuse surfaces.

    Article 8's recursion ``Trace(ray) = Trace(reflected)`` at a mirror is a tail call, so one
    loop over bounces does it: each ray carries the weight of the mirrors it has met. At every
    bounce a miss adds ``weight * sky``; a hit adds ``weight * (1 - mirror) * albedo * (ambient
    + direct light)``; then only mirror hits go on, from just off the surface along the
    reflected direction, with ``weight * mirror``. ``depth`` reflections at most: ``depth + 1``
    rounds of closest hits.
    """
    n = len(rays)
    colour = np.zeros((n, 3), np.float32)
    weight = np.ones((n, 3), np.float32)
    pixel = np.arange(n)  # the ray each path belongs to
    o = rays.origins.astype(np.float32)
    d = rays.directions / np.linalg.norm(rays.directions, axis=1, keepdims=True)
    for bounce in range(depth + 1):  # a loop over bounces
        if not len(pixel):  # every path has left the scene
            break
        hits = tlas.intersect(scene.tlas, Rays(o, d))
        miss = ~hits.hit
        colour[pixel[miss]] += weight[miss] * scene.background(d[miss])
        s = surface_at(scene, hits, o, d)
        k = s.ray
        facing = np.where(((s.outward * d[k]).sum(1) < 0)[:, None], s.outward, -s.outward)
        mirror = scene.mirror[s.inst][:, None].astype(np.float32)
        lit = whitted.AMBIENT + light(scene, s.point, s.normal, facing)
        colour[pixel[k]] += weight[k] * (1 - mirror) * albedo_at(scene, s) * lit
        if bounce == depth:
            break
        go = np.flatnonzero(mirror[:, 0] > 0)
        pixel, weight = pixel[k[go]], weight[k[go]] * mirror[go]
        o, _ = whitted.offset_points(s.point[go], facing[go], whitted.OFFSET_RELATIVE, 0.0)
        d = whitted.reflect(d[k[go]], s.normal[go])
        d = d / np.linalg.norm(d, axis=1, keepdims=True)
    return colour


def accumulate(mean, sample, frame):
    """The running mean after ``frame + 1`` frames (``frame`` counts from 0): the mean of the
    frames so far, ``mean``, moved towards the new ``sample`` by ``1 / (frame + 1)`` of the way,
    in float32 (both (H, W, 3) float32; convert to 8 bits only for display)."""
    mean = np.asarray(mean, np.float32)
    return mean + (np.asarray(sample, np.float32) - mean) / np.float32(frame + 1)


def shadow_share(scene, width, height):
    """Share of the diffuse hit points facing the light (``n . l > 0``) of ``scene``'s view whose
    shadow ray is blocked: the points a shader without shadow rays lights wrongly. One light."""
    rays = scene.default_rays(width, height)
    hits = tlas.intersect(scene.tlas, rays)
    s = surface_at(scene, hits, rays.origins, rays.directions)
    diffuse = scene.mirror[s.inst] < 1
    facing = np.where(
        ((s.outward * rays.directions[s.ray]).sum(1) < 0)[:, None], s.outward, -s.outward
    )
    start, _ = whitted.offset_points(s.point, facing, whitted.OFFSET_RELATIVE, 0.0)
    to_light = (scene.light_position[0].astype(np.float32) - start).astype(np.float32)
    towards = (s.normal * to_light).sum(1) > 0
    shadow = tlas.intersect(
        scene.tlas,
        Rays(start, to_light, t_max=np.float32(1 - whitted.SHADOW_SHORTEN)),
        any_hit=True,
    )
    chosen = diffuse & towards
    return float(shadow.hit[chosen].mean())
