"""Notebook 8's Whitted checks (tutorials/checks_whitted.py) against plausible wrong answers.

Each wrong answer below is a mistake a student could make, written as a student would (a copy
of the reference with the mistake in it, not the check's own variant); its check must fail with
a message that names the mistake's cause (the fragment beside it). The references must pass.
"""

import re
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tutorials"))

import checks_whitted as cw  # noqa: E402
import whitted_solutions as ws  # noqa: E402

from bvhlab import tlas, whitted  # noqa: E402
from bvhlab.core.rays import Rays  # noqa: E402
from bvhlab.shading import albedo_at, surface_at  # noqa: E402

# ---- direct light -----------------------------------------------------------------------


def _light(
    scene, points, normals, facing, *, shadow=True, offset=True, t_max=None, unit=False, power=2
):
    start = whitted.offset_points(points, facing, whitted.OFFSET_RELATIVE, 0.0)[0]
    if not offset:
        start = points
    light = np.zeros_like(points)
    for position, colour in zip(scene.light_position, scene.light_color):
        to_light = (position - start).astype(np.float32)
        dist = np.linalg.norm(to_light, axis=1)
        direction = to_light / dist[:, None] if unit else to_light
        cos = (normals * to_light).sum(axis=1) / dist
        end = np.float32(1 - 1e-4) if t_max is None else t_max
        blocked = np.zeros(len(points), bool)
        if shadow:
            blocked = tlas.intersect(
                scene.tlas, Rays(start, direction, t_max=end), any_hit=True
            ).hit
        lit = (cos > 0) & ~blocked
        light[lit] += colour * (cos[lit] / dist[lit] ** power)[:, None]
    return light


def _light_first_only(scene, points, normals, facing):
    from dataclasses import replace

    one = replace(scene, light_position=scene.light_position[:1], light_color=scene.light_color[:1])
    return ws.direct_light(one, points, normals, facing)


LIGHT_CASES = [
    (lambda *a: _light(*a, shadow=False), "nothing tests whether the way to the light is free"),
    (lambda *a: _light(*a, offset=False), "shadow acne"),
    (lambda *a: _light(*a, t_max=np.float32(np.inf)), "beyond the light"),
    (lambda *a: _light(*a, unit=True), "more than one unit"),
    (lambda *a: _light(*a, power=1), "not with its square"),
    (_light_first_only, "only the first light counts"),
]

# ---- the loop ---------------------------------------------------------------------------


def _loop(scene, rays, depth, light, *, rounds=None, sign="right", twice=False, offset=True):
    rounds = depth + 1 if rounds is None else rounds(depth)
    n = len(rays)
    colour = np.zeros((n, 3), np.float32)
    weight = np.ones((n, 3), np.float32)
    pixel = np.arange(n)
    o, d = rays.origins, rays.directions
    bounce = 0
    while len(pixel) and bounce < rounds:
        hits = tlas.intersect(scene.tlas, Rays(o, d))
        colour[pixel[~hits.hit]] += weight[~hits.hit] * scene.background(d[~hits.hit])
        s = surface_at(scene, hits, o, d)
        k = s.ray
        facing = np.where(((s.outward * d[k]).sum(1) < 0)[:, None], s.outward, -s.outward)
        m = scene.mirror[s.inst][:, None].astype(np.float32)
        lit = whitted.AMBIENT + light(scene, s.point, s.normal, facing)
        colour[pixel[k]] += weight[k] * (1 - m) * albedo_at(scene, s) * lit
        go = np.flatnonzero(m[:, 0] > 0)
        pixel, weight = pixel[k[go]], weight[k[go]] * (m[go] ** 2 if twice else m[go])
        o = whitted.offset_points(s.point[go], facing[go], whitted.OFFSET_RELATIVE, 0)[0]
        if not offset:
            o = s.point[go]
        dk, nk = d[k[go]], s.normal[go]
        dn = (dk * nk).sum(axis=1, keepdims=True)
        d = {"right": dk - 2 * dn * nk, "flipped": 2 * dn * nk - dk}[sign]
        bounce += 1
    return colour


LOOP_CASES = [
    (lambda *a: _loop(*a), None),  # the same loop without mistakes passes (the harness is fair)
    (lambda *a: _loop(*a, rounds=lambda depth: depth), "one bounce short"),
    (lambda *a: _loop(*a, rounds=lambda depth: whitted.MAX_PATH_DEPTH + 1), "with depth"),
    (lambda *a: _loop(*a, sign="flipped"), "head back into the mirror"),
    (lambda *a: _loop(*a, twice=True), "applied twice"),
    (lambda *a: _loop(*a, offset=False), "starts exactly on the mirror"),
]

# ---- the accumulator --------------------------------------------------------------------


def _acc_sum(mean, sample, frame):
    return mean + sample


def _acc_by_frame(mean, sample, frame):
    return (mean * frame + sample) / frame  # frame counted from 1


def _acc_8bit(mean, sample, frame):
    to8 = (np.clip(ws.accumulate(mean, sample, frame), 0, 1) * 255).round().astype(np.uint8)
    return to8.astype(np.float32) / 255  # the mean kept as 8-bit values


def _acc_clamped(mean, sample, frame):
    return ws.accumulate(mean, np.clip(sample, 0, 1), frame)


def _acc_ema(mean, sample, frame):
    return sample if frame == 0 else 0.5 * (mean + sample)


ACC_CASES = [
    (_acc_sum, "that is a sum"),
    (_acc_by_frame, "frame counts from 0"),
    (_acc_8bit, "rounded to 8 bits"),
    (_acc_clamped, "clamped"),
    (_acc_ema, "exponential average"),
]

# ---- the closing exercise ---------------------------------------------------------------

SHARE_CASES = [
    (lambda right: 1 - right, "lit, not of those in shadow"),
    (lambda right: 100 * right, "not a percentage"),
    (lambda right: cw._share_parts()[0] / cw._share_parts()[4], "all pixels"),
    (lambda right: 0.5 * right + 0.02, "not the share"),
]

CASES = {
    "direct_light": (ws.direct_light, LIGHT_CASES),
    "whitted_loop": (ws.whitted_loop, LOOP_CASES),
    "accumulate": (ws.accumulate, ACC_CASES),
    "shadow_share": (None, SHARE_CASES),
}


def test_every_check_has_three_wrong_answers():
    assert set(CASES) == set(cw.CHECKS)
    for name, (_, wrongs) in CASES.items():
        assert sum(cause is not None for _, cause in wrongs) >= 3, name


@pytest.mark.parametrize("name", sorted(CASES))
def test_check_passes_reference(name):
    right = CASES[name][0]
    result = cw.check(name, cw.reference_answer(name) if right is None else right)
    assert result.ok, f"{name}: the reference fails its check: {result.why}"
    assert not cw.check(name, None).ok


IDS = [(name, k) for name in sorted(CASES) for k in range(len(CASES[name][1]))]


@pytest.mark.parametrize("name, k", IDS, ids=[f"{n}-{k}" for n, k in IDS])
def test_check_fails_wrong_answer_naming_its_cause(name, k):
    right, wrongs = CASES[name]
    wrong, cause = wrongs[k]
    if right is None:
        wrong = wrong(cw.reference_answer(name))
    result = cw.check(name, wrong)
    if cause is None:  # the harness's own loop without a mistake
        assert result.ok, result.why
        return
    assert not result.ok, f"{name}: wrong answer {k} passes: {result.why}"
    assert cause.lower() in result.why.lower(), f"{name} {k}: told {result.why!r}"
    if right is None:  # a value check never prints the value
        answer = cw.reference_answer(name)
        for text in (
            f"{answer:.2f}",
            f"{answer:.3f}",
            f"{100 * answer:.1f}",
            f"{100 * answer:.0f}%",
        ):
            assert not re.search(rf"(?<![\d.]){re.escape(text)}(?!\d)", result.why), result.why


def test_check_reports_a_crash_and_a_wrong_shape():
    result = cw.check("direct_light", lambda *a: 1 / 0)
    assert not result.ok and "ZeroDivisionError" in result.why
    assert "shape" in cw.check("direct_light", lambda s, p, n, f: p[:, :2]).why
    assert "shape" in cw.check("accumulate", lambda m, s, f: m[0]).why
