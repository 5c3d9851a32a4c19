"""Pictures of BVHs: traversal heat maps (numpy only) and node boxes level by level (pyvista).

Heat maps colour every pixel of a camera image by the nodes visited or triangles tested for its
primary ray, the classic picture of BVH quality, with a colour bar and its range in the corner.
Level views draw the boxes of chosen depths as *one* line dataset built from numpy arrays, so a
tree of a million triangles draws in seconds; pyvista is imported only there.
"""

from __future__ import annotations

import numpy as np

from bvhlab.core.bvh import BVH
from bvhlab.core.rays import Rays
from bvhlab.trace import trace

#: Anchor colours of the heat map ramp (dark blue, purple, orange, pale yellow), linear RGB.
RAMP = np.array([[0.02, 0.02, 0.12], [0.35, 0.05, 0.45], [0.85, 0.25, 0.15], [1.0, 0.95, 0.6]])

# a 3x5 bitmap font for the colour bar's numbers
_GLYPHS = {
    "0": "111101101101111",
    "1": "010110010010111",
    "2": "111001111100111",
    "3": "111001111001111",
    "4": "101101111001001",
    "5": "111100111001111",
    "6": "111100111101111",
    "7": "111001001001001",
    "8": "111101111101111",
    "9": "111101111001111",
    ".": "000000000000010",
    " ": "000000000000000",
}


def colormap(x: np.ndarray) -> np.ndarray:
    """(..., 3) RGB for values ``x`` in [0, 1] along :data:`RAMP`."""
    x = np.clip(np.asarray(x, np.float64), 0, 1) * (len(RAMP) - 1)
    i = np.minimum(x.astype(int), len(RAMP) - 2)
    f = (x - i)[..., None]
    return (1 - f) * RAMP[i] + f * RAMP[i + 1]


def _text(img, text: str, x: int, y: int, scale: int = 2, colour=(1.0, 1.0, 1.0)) -> None:
    for k, ch in enumerate(text):
        bits = np.array([int(b) for b in _GLYPHS.get(ch, _GLYPHS[" "])], bool).reshape(5, 3)
        block = np.kron(bits, np.ones((scale, scale), bool))
        x0 = x + k * 4 * scale
        region = img[y : y + block.shape[0], x0 : x0 + block.shape[1]]
        region[block[: region.shape[0], : region.shape[1]]] = colour


def heatmap_image(
    values: np.ndarray, width: int, height: int, vmax: float | None = None, bar: int = 48
) -> np.ndarray:
    """An (height, width + bar, 3) float image of ``values`` ((height * width,), row by row)
    with a colour bar on the right, labelled 0 at the bottom and ``vmax`` at the top."""
    values = np.asarray(values, np.float64)
    if values.shape != (width * height,):
        raise ValueError(f"values must have shape ({width * height},), got {values.shape}")
    vmax = float(values.max()) if vmax is None else float(vmax)
    vmax = vmax if vmax > 0 else 1.0
    img = np.zeros((height, width + bar, 3))
    img[:, :width] = colormap(values.reshape(height, width) / vmax)
    ramp = colormap(np.linspace(1, 0, height))[:, None, :]
    img[:, width + 8 : width + 20] = ramp
    scale = max(1, height // 160)
    _text(img, f"{vmax:.0f}", width + 22, 2, scale)
    _text(img, "0", width + 22, height - 6 * scale - 2, scale)
    return img


def traversal_heatmap(
    bvh: BVH,
    width: int = 256,
    height: int = 256,
    what: str = "nodes",
    rays: Rays | None = None,
    vmax: float | None = None,
    **options,
):
    """Heat map of nodes visited (``what="nodes"``) or triangles tested (``"tris"``) per primary
    ray; returns ``(image, counts)``. ``options`` go to :func:`bvhlab.trace.trace` (numpy)."""
    if what not in ("nodes", "tris"):
        raise ValueError(f"what must be 'nodes' or 'tris', got {what!r}")
    rays = rays or Rays.looking_at(bvh.mesh.bounds, width, height)
    hits = trace(bvh, rays, counters=True, **options)
    visited, tested = hits.nodes_visited, hits.tris_tested
    counts = visited if what == "nodes" else tested
    return heatmap_image(counts, width, height, vmax), counts


def level_lines(bvh, depths=None, leaves_only: bool = False, nodes=None):
    """The boxes of the nodes at ``depths`` (default: all) as one pyvista line dataset with a
    ``depth`` cell array; the padding node is skipped. ``leaves_only`` keeps only leaves;
    ``nodes`` (an index array) picks the nodes instead. ``bvh`` may be a BVH or a TLAS."""
    import pyvista as pv

    from bvhlab.core.bvh import node_depths

    depth = node_depths(bvh.nodes)
    if nodes is not None:
        chosen = np.zeros(len(depth), bool)
        chosen[np.asarray(nodes, np.int64)] = True
    else:
        chosen = depth >= 0 if depths is None else np.isin(depth, np.asarray(list(depths)))
    if leaves_only:
        chosen &= bvh.nodes["tri_count"] > 0
    ids = np.flatnonzero(chosen & (depth >= 0))
    lo, hi = bvh.nodes["aabb_min"][ids], bvh.nodes["aabb_max"][ids]
    pick = np.array([[x, y, z] for z in (0, 1) for y in (0, 1) for x in (0, 1)])  # box corners
    corners = np.where(pick[None] == 0, lo[:, None], hi[:, None]).reshape(-1, 3)
    edges = np.array(
        [
            [0, 1],
            [2, 3],
            [4, 5],
            [6, 7],
            [0, 2],
            [1, 3],
            [4, 6],
            [5, 7],
            [0, 4],
            [1, 5],
            [2, 6],
            [3, 7],
        ]
    )
    seg = (edges[None] + 8 * np.arange(len(ids))[:, None, None]).reshape(-1, 2)
    lines = np.concatenate([np.full((len(seg), 1), 2), seg], axis=1).ravel()
    data = pv.PolyData(corners, lines=lines)
    data.cell_data["depth"] = np.repeat(depth[ids], 12)
    return data


def plot_levels(
    bvh: BVH,
    depths=None,
    out: str | None = None,
    size: int = 768,
    show_mesh: bool = True,
    leaves_only: bool = False,
    nodes=None,
    ray=None,
):
    """Draw node boxes coloured by depth (and the mesh): those at ``depths``, only leaves, or the
    given ``nodes`` (for example ``traverse.visited_nodes(bvh, rays)[0]``, with ``ray`` = that
    ray's (origin, end) drawn as a line). Off screen to ``out`` (PNG) when given, else an
    interactive pyvista plotter (in Jupyter too). ``bvh`` may be a TLAS (no mesh is drawn).
    Returns the plotter."""
    import os

    if out is not None and not os.environ.get("DISPLAY"):
        # headless: VTK's wheels render through EGL (Mesa's software renderer without a GPU);
        # naming the EGL window skips the attempt to open an X display
        os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
    import pyvista as pv

    plotter = pv.Plotter(off_screen=out is not None, window_size=(size, size))
    if show_mesh and hasattr(bvh, "mesh"):
        m = bvh.mesh
        faces = np.concatenate([np.full((len(m.faces), 1), 3), m.faces], axis=1).ravel()
        plotter.add_mesh(pv.PolyData(m.vertices, faces), color="lightgrey", opacity=0.35)
    plotter.add_mesh(
        level_lines(bvh, depths, leaves_only, nodes), scalars="depth", cmap="plasma", line_width=1
    )
    if ray is not None:
        plotter.add_mesh(
            pv.Line(np.asarray(ray[0], float), np.asarray(ray[1], float)), color="red", line_width=3
        )
    plotter.view_isometric()
    if out is not None:
        plotter.screenshot(out)
        plotter.close()
    return plotter
