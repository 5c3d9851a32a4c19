"""The checks of notebooks 06 (the article's 32-byte TLAS node), 09 (a warp kernel) and 11 (the
closing exercise) against plausible wrong answers: each must fail with a message naming the
mistake's cause, and the reference must pass (as ``tests/test_tutorials.py`` does for the
others; its ``test_every_check_has_cases`` counts the cases here too).

The wrong kernels are real warp kernels, all in this module so that warp compiles them together
once (on warp-cpu here, on CUDA where there is a device).
"""

import sys
from pathlib import Path

import numpy as np
import pytest

wp = pytest.importorskip("warp")

TUTORIALS = Path(__file__).resolve().parents[1] / "tutorials"
sys.path.insert(0, str(TUTORIALS))

import checks  # noqa: E402
import solutions  # noqa: E402

wp.set_module_options({"enable_backward": False})


# ---- 09: the nearest box each ray enters, one thread per ray -------------------------------


@wp.kernel
def _nearest_box_min_max_swapped(
    origins: wp.array(dtype=wp.vec3),
    directions: wp.array(dtype=wp.vec3),
    box_min: wp.array(dtype=wp.vec3),
    box_max: wp.array(dtype=wp.vec3),
    t_entry: wp.array(dtype=wp.float32),
    box_id: wp.array(dtype=wp.int32),
):
    ray = wp.tid()
    inv = wp.cw_div(wp.vec3(1.0, 1.0, 1.0), directions[ray])
    t_best = wp.float32(wp.inf)
    best = wp.int32(-1)
    for b in range(box_min.shape[0]):
        t1 = wp.cw_mul(box_min[b] - origins[ray], inv)
        t2 = wp.cw_mul(box_max[b] - origins[ray], inv)
        near = wp.min(t1, t2)
        far = wp.max(t1, t2)
        t_near = wp.min(wp.min(near[0], near[1]), near[2])  # the earliest entry: min for max
        t_far = wp.max(wp.max(far[0], far[1]), far[2])
        if t_far >= t_near and t_near < t_best and t_far > 0.0:
            t_best = t_near
            best = b
    t_entry[ray] = t_best
    box_id[ray] = best


@wp.kernel
def _nearest_box_no_inverse(
    origins: wp.array(dtype=wp.vec3),
    directions: wp.array(dtype=wp.vec3),
    box_min: wp.array(dtype=wp.vec3),
    box_max: wp.array(dtype=wp.vec3),
    t_entry: wp.array(dtype=wp.float32),
    box_id: wp.array(dtype=wp.int32),
):
    ray = wp.tid()
    d = directions[ray]  # multiplies by d where the slab test needs 1 / d
    t_best = wp.float32(wp.inf)
    best = wp.int32(-1)
    for b in range(box_min.shape[0]):
        t1 = wp.cw_mul(box_min[b] - origins[ray], d)
        t2 = wp.cw_mul(box_max[b] - origins[ray], d)
        near = wp.min(t1, t2)
        far = wp.max(t1, t2)
        t_near = wp.max(wp.max(near[0], near[1]), near[2])
        t_far = wp.min(wp.min(far[0], far[1]), far[2])
        if t_far >= t_near and t_near < t_best and t_far > 0.0:
            t_best = t_near
            best = b
    t_entry[ray] = t_best
    box_id[ray] = best


@wp.kernel
def _nearest_box_no_t_best_update(
    origins: wp.array(dtype=wp.vec3),
    directions: wp.array(dtype=wp.vec3),
    box_min: wp.array(dtype=wp.vec3),
    box_max: wp.array(dtype=wp.vec3),
    t_entry: wp.array(dtype=wp.float32),
    box_id: wp.array(dtype=wp.int32),
):
    ray = wp.tid()
    inv = wp.cw_div(wp.vec3(1.0, 1.0, 1.0), directions[ray])
    t_best = wp.float32(wp.inf)
    t_hit = wp.float32(wp.inf)
    best = wp.int32(-1)
    for b in range(box_min.shape[0]):
        t1 = wp.cw_mul(box_min[b] - origins[ray], inv)
        t2 = wp.cw_mul(box_max[b] - origins[ray], inv)
        near = wp.min(t1, t2)
        far = wp.max(t1, t2)
        t_near = wp.max(wp.max(near[0], near[1]), near[2])
        t_far = wp.min(wp.min(far[0], far[1]), far[2])
        if t_far >= t_near and t_near < t_best and t_far > 0.0:
            t_hit = t_near  # t_best itself never lowered: every box the ray enters wins
            best = b
    t_entry[ray] = t_hit
    box_id[ray] = best


@wp.kernel
def _nearest_box_one_thread_index(
    origins: wp.array(dtype=wp.vec3),
    directions: wp.array(dtype=wp.vec3),
    box_min: wp.array(dtype=wp.vec3),
    box_max: wp.array(dtype=wp.vec3),
    t_entry: wp.array(dtype=wp.float32),
    box_id: wp.array(dtype=wp.int32),
):
    ray = wp.tid()
    inv = wp.cw_div(wp.vec3(1.0, 1.0, 1.0), directions[ray])
    t_best = wp.float32(wp.inf)
    best = wp.int32(-1)
    for b in range(box_min.shape[0]):
        t1 = wp.cw_mul(box_min[b] - origins[ray], inv)
        t2 = wp.cw_mul(box_max[b] - origins[ray], inv)
        near = wp.min(t1, t2)
        far = wp.max(t1, t2)
        t_near = wp.max(wp.max(near[0], near[1]), near[2])
        t_far = wp.min(wp.min(far[0], far[1]), far[2])
        if t_far >= t_near and t_near < t_best and t_far > 0.0:
            t_best = t_near
            best = b
    t_entry[0] = t_best  # every thread writes the first element, not its own
    box_id[0] = best


@wp.kernel
def _nearest_box_ray_zero(
    origins: wp.array(dtype=wp.vec3),
    directions: wp.array(dtype=wp.vec3),
    box_min: wp.array(dtype=wp.vec3),
    box_max: wp.array(dtype=wp.vec3),
    t_entry: wp.array(dtype=wp.float32),
    box_id: wp.array(dtype=wp.int32),
):
    ray = wp.tid()
    inv = wp.cw_div(wp.vec3(1.0, 1.0, 1.0), directions[0])  # ray 0 for every thread
    t_best = wp.float32(wp.inf)
    best = wp.int32(-1)
    for b in range(box_min.shape[0]):
        t1 = wp.cw_mul(box_min[b] - origins[0], inv)
        t2 = wp.cw_mul(box_max[b] - origins[0], inv)
        near = wp.min(t1, t2)
        far = wp.max(t1, t2)
        t_near = wp.max(wp.max(near[0], near[1]), near[2])
        t_far = wp.min(wp.min(far[0], far[1]), far[2])
        if t_far >= t_near and t_near < t_best and t_far > 0.0:
            t_best = t_near
            best = b
    t_entry[ray] = t_best
    box_id[ray] = best


@wp.kernel
def _nearest_box_exit(
    origins: wp.array(dtype=wp.vec3),
    directions: wp.array(dtype=wp.vec3),
    box_min: wp.array(dtype=wp.vec3),
    box_max: wp.array(dtype=wp.vec3),
    t_entry: wp.array(dtype=wp.float32),
    box_id: wp.array(dtype=wp.int32),
):
    ray = wp.tid()
    inv = wp.cw_div(wp.vec3(1.0, 1.0, 1.0), directions[ray])
    t_best = wp.float32(wp.inf)
    best = wp.int32(-1)
    for b in range(box_min.shape[0]):
        t1 = wp.cw_mul(box_min[b] - origins[ray], inv)
        t2 = wp.cw_mul(box_max[b] - origins[ray], inv)
        near = wp.min(t1, t2)
        far = wp.max(t1, t2)
        t_near = wp.max(wp.max(near[0], near[1]), near[2])
        t_far = wp.min(wp.min(far[0], far[1]), far[2])
        if t_far >= t_near and t_far < t_best and t_far > 0.0:
            t_best = t_far  # where the ray leaves the box, not where it enters
            best = b
    t_entry[ray] = t_best
    box_id[ray] = best


# ---- 06: two 16-bit child indices in one 32-bit word ---------------------------------------


def _pack_shift_8(left, right):
    return (np.asarray(left, np.uint32) | (np.asarray(right, np.uint32) << 8)).astype(np.uint32)


def _pack_swapped(left, right):
    return solutions.pack_children(right, left)


def _pack_no_shift(left, right):
    return np.asarray(left, np.uint32) | np.asarray(right, np.uint32)


def _pack_uint16(left, right):
    # the shift in a 16-bit type: the right child is shifted out of the word
    left, right = np.asarray(left, np.uint16), np.asarray(right, np.uint16)
    return (left | (right << np.uint16(16))).astype(np.uint32)


def _unpack_mask_ff(words):
    words = np.asarray(words, np.uint32)
    return words & 0xFF, words >> 16


def _unpack_swapped(words):
    left, right = solutions.unpack_children(words)
    return right, left


def _unpack_shift_8(words):
    words = np.asarray(words, np.uint32)
    return words & 0xFFFF, words >> 8


def _unpack_no_mask(words):
    words = np.asarray(words, np.uint32)
    return words, words >> 16


# ---- 11: the number of rays from which one tree pays for its build -------------------------


def _rays_ms_as_s(a, b, k):
    return solutions.break_even_rays(
        {**a, "build_ms": a["build_ms"] / 1e3}, {**b, "build_ms": b["build_ms"] / 1e3}, k
    )  # build times taken as seconds: 1000 times too many rays


def _rays_sign(a, b, k):
    return -solutions.break_even_rays(a, b, k)


def _rays_times_k(a, b, k):
    return solutions.break_even_rays(a, b, 1 / k)  # k multiplied where it divides


def _rays_equal_costs_divide(a, b, k):
    # right, except that equal costs divide by zero
    return (b["build_ms"] - a["build_ms"]) / 1e3 / (k * (a["sah_cost"] - b["sah_cost"]))


#: name -> (reference, [(wrong, the cause its message must name), ...])
CASES = {
    "nearest_box": (
        "kernel_solutions.nearest_box",
        [
            (_nearest_box_min_max_swapped, "min and max swapped"),
            (_nearest_box_no_inverse, "reciprocal"),
            (_nearest_box_no_t_best_update, "lower t_best"),
            (_nearest_box_one_thread_index, "wp.tid()"),
            (_nearest_box_ray_zero, "its own ray"),
            (_nearest_box_exit, "leaves the box"),
        ],
    ),
    "pack_children": (
        solutions.pack_children,
        [
            (_pack_shift_8, "shifted by 8"),
            (_pack_swapped, "swapped"),
            (_pack_no_shift, "not shifted"),
            (_pack_uint16, "16-bit type"),
        ],
    ),
    "unpack_children": (
        solutions.unpack_children,
        [
            (_unpack_mask_ff, "0xFF keeps 8 bits"),
            (_unpack_swapped, "swapped"),
            (_unpack_shift_8, "shift by 8"),
            (_unpack_no_mask, "not masked"),
        ],
    ),
    "break_even_rays": (
        solutions.break_even_rays,
        [
            (_rays_ms_as_s, "milliseconds"),
            (_rays_sign, "sign"),
            (_rays_times_k, "divide by k"),
            (_rays_equal_costs_divide, "equal costs"),
        ],
    ),
}


def _reference(name):
    right = CASES[name][0]
    if isinstance(right, str):  # "module.attribute": imported when the test runs
        import importlib

        module, attribute = right.split(".")
        right = getattr(importlib.import_module(module), attribute)
    return right


@pytest.mark.parametrize("name", sorted(CASES))
def test_check_passes_reference(name):
    result = checks.check(name, _reference(name))
    assert result.ok, f"{name}: the reference solution fails its check: {result.why}"
    assert not checks.check(name, None).ok


CASE_IDS = [(name, k) for name in sorted(CASES) for k in range(len(CASES[name][1]))]


@pytest.mark.parametrize("name, k", CASE_IDS, ids=[f"{n}-{k}" for n, k in CASE_IDS])
def test_check_fails_wrong_answer_naming_its_cause(name, k):
    wrong, cause = CASES[name][1][k]
    result = checks.check(name, wrong)
    assert not result.ok, f"{name}: wrong answer {k} passes its check: {result.why}"
    assert cause.lower() in result.why.lower(), (
        f"{name}: wrong answer {k} should be told {cause!r}; the check said {result.why!r}"
    )


def test_kernel_stub_is_not_done_and_a_function_is_refused():
    """The notebook's stub (a kernel that writes nothing) is 'not done' without a launch; a
    plain Python function in place of the kernel is told to use @wp.kernel."""

    @wp.kernel
    def stub(
        origins: wp.array(dtype=wp.vec3),
        directions: wp.array(dtype=wp.vec3),
        box_min: wp.array(dtype=wp.vec3),
        box_max: wp.array(dtype=wp.vec3),
        t_entry: wp.array(dtype=wp.float32),
        box_id: wp.array(dtype=wp.int32),
    ):
        ray = wp.tid()  # noqa: F841

    result = checks.check("nearest_box", stub)
    assert not result.ok and result.why.startswith("not done")
    result = checks.check("nearest_box", lambda *args: None)
    assert not result.ok and "@wp.kernel" in result.why


def test_article_nodes_round_trip_and_refuse_what_does_not_fit():
    """bvhlab's TLAS in the article's layout and back: the same children and instances; more
    nodes than 16 bits address, or a leaf of two instances, raise ValueError."""
    from bvhlab import binned, tlas
    from bvhlab.core import shapes
    from bvhlab.core.bvh import NODE_DTYPE
    from bvhlab.core.instances import Instances, scaling

    blas = binned.build(shapes.make("sphere:80"))
    m = np.repeat(scaling([0.2] * 3)[None], 40, axis=0)
    m[:, :3, 3] = np.random.default_rng(1).uniform(-3, 3, (40, 3))
    top = tlas.build(Instances.of(blas, m))
    packed = solutions.to_article_nodes(top.nodes, top.inst_index)
    assert packed.dtype.itemsize == 32
    left, right, inst = solutions.from_article_nodes(packed)
    inner = (top.nodes["tri_count"] == 0) & (top.nodes["left_first"] > 0)
    assert np.array_equal(left[inner], top.nodes["left_first"][inner])
    assert np.array_equal(right[inner], top.nodes["left_first"][inner] + 1)
    leaf = top.nodes["tri_count"] > 0
    assert np.array_equal(inst[leaf], top.inst_index[top.nodes["left_first"][leaf]])
    assert (inst[inner] == -1).all()
    with pytest.raises(ValueError, match="65,535"):
        solutions.to_article_nodes(np.zeros(65_537, NODE_DTYPE), np.zeros(1, np.uint32))
    solutions.to_article_nodes(np.zeros(65_536, NODE_DTYPE), np.zeros(1, np.uint32))  # fits
    crowd = np.repeat(m[:1], 8, axis=0)  # 8 instances in one spot: binned keeps them together
    grouped = tlas.build(Instances.of(blas, crowd), "binned")
    assert (grouped.nodes["tri_count"] > 1).any()
    with pytest.raises(ValueError, match="one instance"):
        solutions.to_article_nodes(grouped.nodes, grouped.inst_index)
