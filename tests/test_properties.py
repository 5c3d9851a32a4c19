"""Property-based tests: random meshes and rays, every builder, variant and CPU backend.

The property is exact: with the conservative slab test (which never culls a box the ray
touches), traversal returns bit for bit the distance of a float32 brute force with the same
triangle test, so the tree never hides the closest hit. (Against the float64 oracle, float32
Möller–Trumbore can legitimately differ at shared edges; the fixed tests check that agreement on
the real meshes, and test_robust the leaks.)
"""

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from bvhlab import binned, naive, oracle, sah, traverse
from bvhlab.core import bvh as bvh_module
from bvhlab.core.mesh import Mesh
from bvhlab.core.rays import Rays

BUILDS = {"naive": naive.build, "sah": sah.build, "binned": binned.build}
VARIANTS = ["mt-conservative", "watertight-conservative"]


@st.composite
def scenes(draw):
    seed = draw(st.integers(0, 2**31 - 1))
    n_tris = draw(st.integers(1, 60))
    spread = draw(st.sampled_from([1e-2, 1.0, 100.0]))
    rng = np.random.default_rng(seed)
    base = rng.uniform(-spread, spread, (n_tris, 1, 3))
    size = spread * draw(st.sampled_from([1e-3, 0.1, 1.0]))
    corners = base + rng.uniform(-size, size, (n_tris, 3, 3))
    if draw(st.booleans()):  # some degenerate triangles: repeated corners
        corners[: n_tris // 3, 2] = corners[: n_tris // 3, 1]
    mesh = Mesh.from_triangles(corners)
    rays = Rays.random(mesh.bounds + np.array([[-1e-3], [1e-3]]), 64, seed=seed % 1000)
    return mesh, rays


@settings(
    max_examples=40, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow]
)
@given(scenes(), st.sampled_from(list(BUILDS)), st.sampled_from(range(len(VARIANTS))))
def test_traversal_equals_oracle_and_invariants_hold(scene, method, variant):
    mesh, rays = scene
    tree = BUILDS[method](mesh)
    bvh_module.check(tree)
    intersection = VARIANTS[variant]
    _, t_ref = oracle.intersect_brute(mesh, rays, dtype=np.float32, intersection=intersection)
    hits = traverse.intersect(tree, rays, intersection=intersection)
    np.testing.assert_array_equal(hits.t, t_ref.astype(np.float32))
    try:
        import warp  # noqa: F401
    except ImportError:
        return
    from bvhlab.backends import warp_trace

    got = warp_trace.intersect(tree, rays, intersection=intersection)
    np.testing.assert_array_equal(got.record, hits.record)
