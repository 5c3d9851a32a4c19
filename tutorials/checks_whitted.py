"""Check cells of notebook 8's Whitted loop, kept apart from ``checks.py``: ``check(name,
value)`` works as there and returns the same :class:`checks.Result`.

* ``direct_light(scene, points, normals, facing)``: the light of the point lights with shadow
  rays, compared with the reference on a test scene 10,000 units from the origin (where a
  shadow ray started on the surface hits it) with a blocker under each light and a lid over
  it (which only a shadow ray that runs past the light can reach);
* ``whitted_loop(scene, rays, depth, light)``: mirrors, diffuse surfaces and the sky, on the
  same scene at three depths;
* ``accumulate(mean, sample, frame)``: the running mean of the frames, on frames of its own;
* ``shadow_share``: the closing exercise's value, on article 8's scene (:func:`article8_scene`).

When an answer is wrong, the check compares it with what each known mistake gives and names
the mistake it matches (no shadow ray, no offset, ``t_max`` past the light, a reflection with
the wrong sign, depth off by one, ...); messages say what is wrong, never the right values.
"""

from __future__ import annotations

import functools

import numpy as np
import whitted_solutions as ws
from checks import Result, run_check

from bvhlab import binned, tlas, whitted
from bvhlab.core import shapes
from bvhlab.core.instances import Instances, rotation, scaling, translation
from bvhlab.core.rays import Rays
from bvhlab.shading import Scene, Texture, albedo_at, surface_at

#: name -> (what it checks, checker(value) -> (ok, why))
CHECKS: dict = {}
#: name -> answer() for the checks of a value
ANSWERS: dict = {}


def check(name: str, value) -> Result:
    """Check ``value`` against check ``name`` (as :func:`checks.check`)."""
    return run_check(CHECKS, name, value)


def _register(name: str, about: str, answer=None):
    def wrap(checker):
        CHECKS[name] = (about, checker)
        if answer is not None:
            ANSWERS[name] = answer
        return checker

    return wrap


def reference_answer(name: str):
    """The right answer of a value check."""
    return ANSWERS[name]()


# ---------------------------------------------------------------------------------------------
# article 8's scene


def article8_teapot_and_bricks():
    """``(mesh, texture)``: the series' teapot.obj and bricks.png, or bvhlab's torus and
    scikit-image's brick photograph where the files are not here."""
    import helpers

    from bvhlab.scenes import shaded

    teapot = helpers.series_mesh("teapot", fallback=shapes.torus)
    bricks_file = helpers.data_dir() / "bricks.png"
    bricks = Texture.read(bricks_file) if bricks_file.exists() else shaded.skimage_texture("brick")
    return teapot, bricks


@functools.lru_cache(maxsize=1)
def article8_scene() -> Scene:
    """Article 8's scene at its first frame: 16 teapots (scale 1.5) on a 4 x 4 grid 2.5 apart;
    the odd instances are perfect mirrors, the even ones diffuse with bricks; where ``x + z`` of
    the grid cell is even the teapot hovers at its starting height (5, 4, 3, 2, 1, 5, 4, 3 by
    pairs), elsewhere it stands at ``y = 0`` (it spins about y later on); one point light at
    (3, 10, 2) of colour (150, 150, 120); the camera at (0, -2, -8.5), pitched up by 0.65 rad,
    its screen 2 x 2 at distance 1.5 (a vertical field of view of 2 atan(1 / 1.5)). The sky is
    bvhlab's procedural one (the article's HDR photograph is not distributed)."""
    teapot, bricks = article8_teapot_and_bricks()
    i = np.arange(16)
    x, z = i // 4, i % 4
    height = np.array([5, 4, 3, 2, 1, 5, 4, 3])[i // 2] * ((x + z) % 2 == 0)
    m = np.repeat(scaling(1.5)[None], 16, axis=0)
    m[:, :3, 3] = np.stack([(x - 1.5) * 2.5, height, (z - 1.5) * 2.5], axis=1)
    eye = np.array([0.0, -2.0, -8.5])
    pitch = 0.65
    return Scene(
        tlas.build(Instances.of(binned.build(teapot), m)),
        [(1.0, 1.0, 1.0)] * 16,
        [0] * 16,
        [bricks],
        mirror=(i % 2).astype(np.float64),
        light_position=[(3.0, 10.0, 2.0)],
        light_color=[(150.0, 150.0, 120.0)],
        name="article 8",
        camera={
            "eye": eye,
            "target": eye + [0.0, np.sin(pitch), np.cos(pitch)],
            "fov": float(np.degrees(2 * np.arctan(1 / 1.5))),
        },
    )


# ---------------------------------------------------------------------------------------------
# the test scene of the direct light and the loop

#: The test scene's distance from the origin: far enough that float32 rounding of a hit point
#: (steps of about 1e-3 there) puts many shadow and reflected rays below their own surface.
FAR = 1.0e4


@functools.lru_cache(maxsize=1)
def test_scene() -> Scene:
    """A floor, a slab that shadows it, a diffuse and a mirror sphere, two part-mirror walls
    facing each other (the far one leans back, the other is behind the camera: paths bounce
    between them until the depth limit), two lights, each with a lid above it; all boxes and
    spheres of two BLAS, 10,000 units along x."""
    cube = binned.build(shapes.box((1.0, 1.0, 1.0)))
    ball = binned.build(shapes.smooth_sphere(80))
    lights = np.array([(FAR - 2.0, 6.0, 2.0), (FAR + 3.0, 5.0, -1.0)])
    at = [
        translation([FAR, -0.05, 0]) @ scaling([8, 0.1, 8]),  # floor, top at y = 0
        translation([FAR - 1.0, 2.6, 1.0]) @ scaling([1.6, 0.2, 1.6]),  # the slab
        translation([FAR + 1.5, 0.8, 0.6]) @ scaling(0.8),
        translation([FAR - 1.6, 0.9, -1.5]) @ scaling(0.9),
        translation([FAR + 0.3, 3.0, -3.0])
        @ rotation([1, 0, 0], -0.25)
        @ rotation([0, 1, 0], 0.2)
        @ scaling([7, 8, 0.15]),
        translation([FAR, 3.0, 10.0]) @ scaling([30, 12, 0.15]),
        translation(lights[0] + [0, 1.2, 0]) @ scaling([3, 0.05, 3]),
        translation(lights[1] + [0, 1.2, 0]) @ scaling([3, 0.05, 3]),
    ]
    return Scene(
        tlas.build(Instances([cube, ball], np.array([0, 0, 1, 1, 0, 0, 0, 0]), np.stack(at))),
        [
            (0.8, 0.75, 0.7),
            (0.6, 0.7, 0.9),
            (0.9, 0.4, 0.3),
            (1.0, 1.0, 1.0),
            (0.9, 0.9, 0.9),
            (0.9, 0.9, 0.9),
            (0.5, 0.5, 0.5),
            (0.5, 0.5, 0.5),
        ],
        mirror=[0.0, 0.0, 0.0, 1.0, 0.7, 0.9, 0.0, 0.0],
        light_position=lights,
        light_color=[(40.0, 38.0, 34.0), (20.0, 24.0, 30.0)],
        name="check scene",
        camera={"eye": (FAR + 0.3, 4.6, 7.5), "target": (FAR, 0.6, -0.8), "fov": 50.0},
    )


def facing_normals(outward, directions):
    """(K, 3) geometric normals turned towards the side the rays come from."""
    front = (outward * directions).sum(axis=1) < 0
    return np.where(front[:, None], outward, -outward)


@functools.lru_cache(maxsize=1)
def _light_inputs():
    scene = test_scene()
    rays = scene.default_rays(48, 36)
    hits = tlas.intersect(scene.tlas, rays)
    s = surface_at(scene, hits, rays.origins, rays.directions)
    return scene, s.point, s.normal, facing_normals(s.outward, rays.directions[s.ray])


def _light_variant(scene, points, normals, facing, mistake=None):
    """The direct light as a student making ``mistake`` would compute it (None: right)."""
    start = {
        "no offset": points,
        "offset below": whitted.offset_points(points, facing, whitted.OFFSET_RELATIVE, 0.0)[1],
    }.get(mistake, whitted.offset_points(points, facing, whitted.OFFSET_RELATIVE, 0.0)[0])
    light = np.zeros(points.shape, np.float32)
    lights = list(zip(scene.light_position, scene.light_color))
    for position, colour in lights[:1] if mistake == "first light" else lights:
        to_light = (position.astype(np.float32) - start).astype(np.float32)
        dist2 = (to_light * to_light).sum(axis=1)
        dist = np.sqrt(dist2)
        cos = (normals * to_light).sum(axis=1) / dist
        direction, t_max = to_light, np.float32(1 - whitted.SHADOW_SHORTEN)
        if mistake == "t_max inf":
            t_max = np.float32(np.inf)
        if mistake == "unit t_max":
            direction = to_light / dist[:, None]
        blocked = tlas.intersect(scene.tlas, Rays(start, direction, t_max=t_max), any_hit=True).hit
        if mistake == "no shadow":
            blocked = np.zeros_like(blocked)
        lit = (cos > 0) & ~blocked
        factor = {
            "no falloff": cos,
            "distance": cos / dist,
            "no cos": 1 / dist2,
        }.get(mistake, cos / dist2)
        light[lit] += colour.astype(np.float32) * factor[lit, None]
    return light


#: direct light mistakes -> what the check says (the cause, never the values)
LIGHT_MISTAKES = {
    "no shadow": (
        "points in the shadow of another object get light: nothing tests whether the way to "
        "the light is free (cast a shadow ray from each point towards each light)"
    ),
    "no offset": (
        "lit points come out dark in speckles (shadow acne): the shadow ray starts exactly on "
        "the surface, rounding puts some starts below it, and the ray hits the surface it "
        "leaves; move the start off the surface first (whitted.offset_points)"
    ),
    "offset below": (
        "most points are shadowed by their own surface: the start was moved to the far side; "
        "move it along the normal on the side the ray came from (the first of offset_points)"
    ),
    "t_max inf": (
        "points are shadowed by geometry beyond the light: the shadow ray's interval must end "
        "just short of the light (t_max), not run on to infinity"
    ),
    "unit t_max": (
        "blockers more than one unit from the point are missed: with a unit direction t counts "
        "distance, so t_max near 1 ends the ray after one unit; aim at the light with the "
        "unnormalised direction light - start (the light at t = 1)"
    ),
    "first light": "only the first light counts: add up every light of scene.light_position",
    "no falloff": "the light does not fall off with distance: divide by the squared distance",
    "distance": "the light falls off with the distance, not with its square",
    "no cos": (
        "the light ignores the angle it arrives at: multiply by n . l, the cosine between the "
        "normal and the unit direction to the light"
    ),
}


def _close_rows(a, b, rtol=1e-2, atol=1e-4):
    """(K,) bool: rows of a and b equal to float rounding (the start point and the order of the
    operations may differ a little from the reference's)."""
    return np.isclose(a, b, rtol=rtol, atol=atol).all(axis=1)


def _matches(got, want, variant, rtol=1e-2):
    """Whether ``got`` is what ``variant`` (a known mistake) gives: equal to it nearly
    everywhere, and on nine in ten of the rows where it differs from the right answer."""
    wrong = ~_close_rows(got, want, rtol)
    like = _close_rows(got, variant, rtol)
    return wrong.any() and like.mean() >= 0.97 and like[wrong].mean() >= 0.9


@functools.cache
def _light_of(mistake):
    return _light_variant(*_light_inputs(), mistake)


@_register("direct_light", "direct_light(scene, points, normals, facing)")
def _check_direct_light(f):
    scene, points, normals, facing = _light_inputs()
    got = np.asarray(f(scene, points.copy(), normals.copy(), facing.copy()), np.float64)
    want = _light_of(None)
    if got.shape != want.shape:
        return False, f"returns shape {got.shape}, expected {want.shape} (one RGB row per point)"
    same = _close_rows(got, want)
    if same.mean() >= 0.99:
        return True, (
            f"the light at {len(points)} points of a scene {FAR:,.0f} units from the origin, "
            "with blockers, lids over the lights and two lights, agrees with the reference"
        )
    for mistake, why in LIGHT_MISTAKES.items():
        if _matches(got, want, _light_of(mistake)):
            return False, why
    shadowed = (want == 0).all(axis=1) & (_light_of("no shadow") > 0).any(axis=1)
    lit = ~shadowed & (want > 0).any(axis=1)
    wrong = ~same
    if (wrong & shadowed & (got > 0).any(axis=1)).mean() > 0.01:
        return False, (
            f"{int((wrong & shadowed).sum())} of {int(shadowed.sum())} points in shadow get "
            "light: is every shadow ray tested, over the whole way to the light?"
        )
    if (wrong & lit & (got == 0).all(axis=1)).mean() > 0.01:
        return False, (
            f"{int((wrong & lit).sum())} of {int(lit.sum())} lit points get no light: what "
            "blocks their shadow rays (their own surface? something past the light?)"
        )
    return False, (
        f"{int(wrong.sum())} of {len(points)} points get a different amount of light: check "
        "colour * cos / distance^2, summed over the lights"
    )


# ---------------------------------------------------------------------------------------------
# the loop


def _loop_variant(scene, rays, depth, mistake=None):
    """The reflection loop as a student making ``mistake`` would write it (None: right)."""
    n = len(rays)
    colour = np.zeros((n, 3), np.float32)
    weight = np.ones((n, 3), np.float32)
    pixel = np.arange(n)
    o = rays.origins.astype(np.float32)
    d = rays.directions / np.linalg.norm(rays.directions, axis=1, keepdims=True)
    rounds = {"one bounce fewer": depth, "one bounce more": depth + 2}
    rounds = rounds.get(mistake, whitted.MAX_PATH_DEPTH + 1 if mistake == "no depth" else depth + 1)
    for bounce in range(rounds):
        if not len(pixel):
            break
        hits = tlas.intersect(scene.tlas, Rays(o, d))
        miss = ~hits.hit
        if mistake != "no sky":
            w = np.ones_like(weight[miss]) if mistake == "unweighted" else weight[miss]
            colour[pixel[miss]] += w * scene.background(d[miss])
        s = surface_at(scene, hits, o, d)
        k = s.ray
        facing = facing_normals(s.outward, d[k])
        mirror = scene.mirror[s.inst][:, None].astype(np.float32)
        ambient = 0 if mistake == "no ambient" else whitted.AMBIENT
        lit = ambient + ws.direct_light(scene, s.point, s.normal, facing)
        share = 1 if mistake == "full diffuse" else 1 - mirror
        w = np.ones_like(weight[k]) if mistake == "unweighted" else weight[k]
        colour[pixel[k]] += w * share * albedo_at(scene, s) * lit
        if bounce == rounds - 1:
            break
        go = np.flatnonzero(mirror[:, 0] > 0)
        km = mirror[go] ** 2 if mistake == "twice" else mirror[go]
        pixel, weight = pixel[k[go]], weight[k[go]] * km
        o = whitted.offset_points(s.point[go], facing[go], whitted.OFFSET_RELATIVE, 0.0)[0]
        if mistake == "no offset":
            o = s.point[go]
        dk, nk = d[k[go]], s.normal[go]
        dn = (dk * nk).sum(axis=1, keepdims=True)
        d = 2 * dn * nk - dk if mistake == "flipped" else dk - 2 * dn * nk
        d = d / np.linalg.norm(d, axis=1, keepdims=True)
    return colour


LOOP_DEPTHS = (0, 1)

LOOP_MISTAKES = {
    "one bounce fewer": (
        "one bounce short: depth counts reflections, so depth 0 still shades the first hit and "
        "depth d follows d reflected rays (depth + 1 rounds of hits)"
    ),
    "one bounce more": "one bounce too many: depth d allows d reflections, not d + 1",
    "no depth": (
        "the result does not change with depth: the loop must stop after depth reflections "
        "(a ray between two mirrors would bounce for ever)"
    ),
    "flipped": (
        "the reflected rays head back into the mirror instead of away from it: a sign in the "
        "reflection formula (d points towards the surface, so d . n < 0 there)"
    ),
    "twice": (
        "each mirror's share is applied twice: the path's weight picks up a mirror's share once, "
        "when the reflected ray is made"
    ),
    "full diffuse": (
        "mirrors also add their full diffuse colour: the diffuse part of a hit is weighted by "
        "1 - mirror"
    ),
    "unweighted": (
        "what a mirror shows is added at full strength: multiply every colour a path adds by "
        "the path's weight (the product of the mirrors it met)"
    ),
    "no sky": "rays that leave the scene add nothing: they see the sky, scene.background(d)",
    "no ambient": "unlit diffuse points are black: add whitted.AMBIENT to the direct light",
    "no offset": (
        "mirrors show speckles: a reflected ray that starts exactly on the mirror can hit it "
        "again at once; start it off the surface (whitted.offset_points)"
    ),
}


@functools.lru_cache(maxsize=1)
def _loop_inputs():
    """The test scene with its first light only (the loop's check is about the loop; the light
    has its own check) and its camera rays."""
    import dataclasses

    scene = test_scene()
    one = dataclasses.replace(
        scene, light_position=scene.light_position[:1], light_color=scene.light_color[:1]
    )
    return one, one.default_rays(24, 18)


@functools.cache
def _loop_of(mistake, depth):
    scene, rays = _loop_inputs()
    return _loop_variant(scene, rays, depth, mistake)


#: Mistakes that change nothing before the first reflection (depth 0 is right with them).
AFTER_FIRST_HIT = {"flipped", "twice", "unweighted", "no offset"}


@_register("whitted_loop", "whitted_loop(scene, rays, depth, light)")
def _check_whitted_loop(f):
    scene, rays = _loop_inputs()
    got = [np.asarray(f(scene, rays, depth, ws.direct_light), np.float64) for depth in LOOP_DEPTHS]
    want = [_loop_of(None, depth) for depth in LOOP_DEPTHS]
    if got[0].shape != want[0].shape:
        return False, f"returns shape {got[0].shape}, expected {want[0].shape} (RGB per ray)"
    same = [_close_rows(g, w, rtol=1e-3).mean() for g, w in zip(got, want)]
    if min(same) >= 0.99:
        return True, (
            f"{len(rays)} paths at depths {', '.join(map(str, LOOP_DEPTHS))} over mirrors, a "
            "half mirror, diffuse surfaces and the sky agree with the reference"
        )
    first_right = same[0] >= 0.99
    # only the mistakes that fit the first hits (right or wrong), at the depths that tell
    depths = [k for k, depth in enumerate(LOOP_DEPTHS) if depth > 0 or not first_right]
    for mistake, why in LOOP_MISTAKES.items():
        if (mistake in AFTER_FIRST_HIT) != first_right:
            continue
        variant = [_loop_of(mistake, LOOP_DEPTHS[k]) for k in depths]
        if _matches(
            np.concatenate([got[k] for k in depths]),
            np.concatenate([want[k] for k in depths]),
            np.concatenate(variant),
        ):
            return False, why
    first = next(k for k, s in enumerate(same) if s < 0.99)
    return False, (
        f"at depth {LOOP_DEPTHS[first]}, {int(round((1 - same[first]) * len(rays)))} of "
        f"{len(rays)} paths differ"
        + (
            ": already the first hits (depth 0), so look at the sky, ambient and diffuse parts"
            if first == 0
            else ": the first hits are right, so look at the reflected rays and their weights"
        )
    )


# ---------------------------------------------------------------------------------------------
# the accumulator


@functools.lru_cache(maxsize=1)
def _frames():
    """20 frames of 6 x 8 RGB samples, some brighter than 1 (as light can be)."""
    rng = np.random.default_rng(8)
    return (rng.random((20, 6, 8, 3)) * np.where(rng.random((6, 8, 3)) < 0.25, 3.0, 1.0)).astype(
        np.float32
    )


def _run_accumulate(f, frames):
    """The means after each frame; stops early at a mean of the wrong shape."""
    mean = np.zeros(frames.shape[1:], np.float32)
    means = []
    for frame, sample in enumerate(frames):  # a loop over frames
        mean = f(mean, sample.copy(), frame)
        means.append(np.asarray(mean))
        if means[-1].shape != frames.shape[1:]:
            break
    return means


@_register("accumulate", "accumulate(mean, sample, frame)")
def _check_accumulate(f):
    frames = _frames()
    want = (
        np.cumsum(frames.astype(np.float64), axis=0)
        / np.arange(1, len(frames) + 1)[:, None, None, None]
    )
    with np.errstate(all="ignore"):
        got = _run_accumulate(f, frames)
    if got[-1].shape != frames.shape[1:]:
        return False, f"returns shape {got[-1].shape}, expected {frames.shape[1:]}"
    if np.asarray(got[-1]).dtype == np.uint8:
        return False, (
            "returns 8-bit values: keep the accumulator in float32 and convert to 8 bits only "
            "for display, or every frame's rounding stays in the mean"
        )
    got = np.asarray(got, np.float64)
    ok = np.isclose(got, want, rtol=1e-5, atol=1e-6).all(axis=(1, 2, 3))
    if ok.all():
        return True, f"the running mean over {len(frames)} frames equals the mean of the frames"
    if not np.isfinite(got[0]).all() or np.allclose(got[0], 0):
        return False, (
            "the first frame (frame = 0) does not give the frame itself: frame counts from 0, "
            "so the new sample's weight must be 1 / (frame + 1), never 1 / frame"
        )
    if np.allclose(got[1], frames[0] + frames[1], rtol=1e-5):
        return False, "the result grows with every frame: that is a sum; divide it into a mean"
    if np.allclose(got * 255, np.round(got * 255), atol=1e-3):
        return False, (
            "your mean moves in steps of 1/255: it was rounded to 8 bits before averaging; "
            "keep float32 throughout and convert only for display"
        )
    if got.max() <= 1 + 1e-6 < want.max():
        return False, (
            "values above 1 were clamped before averaging: the float accumulator keeps them "
            "(a bright pixel may be brighter than white until it is displayed)"
        )
    ema = [frames[0]]
    for sample in frames[1:]:
        ema.append(0.5 * (ema[-1] + sample))
    if np.allclose(got, np.asarray(ema), rtol=1e-5):
        return False, (
            "the latest frame always weighs half: an exponential average, not the mean; frame "
            "k of n must weigh 1/n, so the new sample gets 1 / (frame + 1)"
        )
    k = int(np.flatnonzero(~ok)[0])
    return False, (
        f"after frame {k} (counting from 0) the mean differs from the mean of frames 0..{k}"
        + (": the first frames are right, so look at the weight of later ones" if k else "")
    )


# ---------------------------------------------------------------------------------------------
# the closing exercise: how much of the article's view is in shadow?

SHARE_SIZE = 48


@functools.lru_cache(maxsize=1)
def _share_parts():
    """``(blocked, facing diffuse, diffuse, hits, pixels)``: counts over the article's view."""
    scene = article8_scene()
    rays = scene.default_rays(SHARE_SIZE, SHARE_SIZE)
    hits = tlas.intersect(scene.tlas, rays)
    s = surface_at(scene, hits, rays.origins, rays.directions)
    diffuse = scene.mirror[s.inst] < 1
    facing = facing_normals(s.outward, rays.directions[s.ray])
    light = ws.direct_light(scene, s.point, s.normal, facing)
    start, _ = whitted.offset_points(s.point, facing, whitted.OFFSET_RELATIVE, 0.0)
    towards = (s.normal * (scene.light_position[0] - start)).sum(axis=1) > 0
    blocked = diffuse & towards & (light == 0).all(axis=1)
    return (
        int(blocked.sum()),
        int((diffuse & towards).sum()),
        int(diffuse.sum()),
        len(s.ray),
        len(rays),
    )


@functools.lru_cache(maxsize=1)
def _share_answer():
    blocked, chosen, *_ = _share_parts()
    return blocked / chosen


@functools.lru_cache(maxsize=1)
def _share_wrong():
    blocked, chosen, diffuse, hit, pixels = _share_parts()
    return {
        "the share of those points that are lit, not of those in shadow": 1 - blocked / chosen,
        "divided by all pixels of the image, not by the diffuse points facing the light": blocked
        / pixels,
        "divided by every hit point, mirrors too: count only the diffuse points facing the light": (
            blocked / hit
        ),
        "points turned away from the light count too: keep only those with n . l > 0": (
            (blocked + diffuse - chosen) / diffuse
        ),
    }


@_register("shadow_share", "the share, a number between 0 and 1", answer=_share_answer)
def _check_shadow_share(value):
    value = float(value)
    right = _share_answer()
    if abs(value - right) <= 0.01 * right + 1e-9:
        return True, (
            f"right: in the article's view at {SHARE_SIZE} x {SHARE_SIZE}, that share of the "
            "diffuse points facing the light is lit by article 8 though a shadow ray finds it "
            "blocked"
        )
    if 1 < value <= 100 and abs(value / 100 - right) <= 0.01 * right:
        return False, "give a fraction between 0 and 1, not a percentage"
    for why, wrong in _share_wrong().items():
        if abs(value - wrong) <= 0.01 * abs(wrong) + 1e-9:
            return False, why
    if not 0 <= value <= 1:
        return False, "a share lies between 0 and 1"
    return False, (
        f"not the share of the {SHARE_SIZE} x {SHARE_SIZE} view's diffuse points facing the "
        "light (n . l > 0) whose shadow ray is blocked"
    )
