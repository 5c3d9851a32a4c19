"""warp kernels of the binned SAH builder: the numpy builder of :mod:`bvhlab.binned` (with the
engine of :mod:`bvhlab.build`), one tree level per round of launches.

Read this beside the numpy reference: the same bins, the same float32 (and float64) arithmetic
in the same order, the same cost rule, leaf rule and limits, the same stable partition and the
same node numbering, so the tree comes out the same.

Work is cut into *items*: an item is a run of at most ``chunk`` consecutive slots of one node
(a node of ``count`` slots has ``ceil(count / chunk)`` items). One thread takes one item and
loops over its slots, accumulating bins on its own stack (no atomics at all; :func:`bin_node`
and :func:`bin_part`, native functions whose bins never leave them): a node of one item decides
its split in that same thread; the items of a bigger node write their bins to a partial record
(``multi`` index) that a per-node kernel merges. Every kernel writes only what its own node or
item owns, so a launch may be cut into pieces that run side by side (the CPU path runs them on
several threads), and the result does not depend on how it is cut.

Per level ``S`` nodes, ``I`` items, ``m`` slots; the launches are, in order:

1. :func:`bin_items` (I): bin the centroids on all three axes; single-item nodes choose;
2. :func:`choose_multi` (S, only when some node has several items): merge and choose;
3. :func:`plan_nodes` (S): the engine's limits (no empty child, leaf size, depth), the node's
   record, and per node the counts the prefix sum turns into offsets;
4. a prefix sum (``wp.utils.array_scan``) over the node counts;
5. :func:`emit_children` (S): the next level's nodes and items;
6. :func:`partition_items` (I): the stable partition into the next level's slots, leaves'
   triangles, one-triangle children, and the children's centroid bounds (their boxes come from
   the chosen plane's bins, or are gathered here for a split by slot order);
7. :func:`merge_child_bounds` (S, only with multi-item nodes).

On the CPU, from the first level at which no node holds more than a few thousand slots, the rest
of the tree takes two launches: :func:`finish_subtrees` (one thread builds each node's whole
subtree, depth first, with the same decisions and partition) and, after a scan of its split
counts per depth, :func:`place_subtrees` (each node record to the id the level rounds would give
it).
"""

import warp as wp

from bvhlab.kernels.traverse import Node

wp.set_module_options({"enable_backward": False, "optimization_level": 3})

#: The most bins per axis the kernels hold per thread (registers / stack).
MAX_BINS = 32
MAXB = wp.constant(MAX_BINS)
#: The most primitives one leaf may hold (:data:`bvhlab.build.MAX_LEAF_SIZE`).
LEAF_CAP = wp.constant(16)
#: Components of a node's plan vector (scanned into offsets).
PLAN = wp.types.vector(length=5, dtype=wp.int32)
# A node's merged bins (choose_multi) as local vectors and matrices (bin k * MAX_BINS + j is bin
# j of axis k; a box is a row): unlike in-kernel arrays, whose every access reloads a runtime
# stride and shape, these index with compile-time sizes
BIN_COUNTS = wp.types.vector(length=3 * MAX_BINS, dtype=wp.int32)
BIN_BOXES = wp.types.matrix(shape=(3 * MAX_BINS, 4), dtype=wp.float32)
PLAN_SPLIT, PLAN_NODES, PLAN_SLOTS, PLAN_ITEMS, PLAN_MULTI = 0, 1, 2, 3, 4
INF = wp.constant(float("inf"))


# wp.min / wp.max on floats follow C's fmin / fmax (a NaN operand is skipped), which costs a
# second compare and select per component and keeps clang from emitting plain min / max
# instructions. Nothing here is NaN (boxes of finite corners, empty boxes at +-inf), and where
# nothing is NaN these are the same values, the same operand on a tie (so signed zeros agree).
@wp.func
def fmin(a: float, b: float):
    return wp.where(b < a, b, a)


@wp.func
def fmax(a: float, b: float):
    return wp.where(b > a, b, a)


@wp.func
def vmin(a: wp.vec3, b: wp.vec3):
    return wp.vec3(fmin(a[0], b[0]), fmin(a[1], b[1]), fmin(a[2], b[2]))


@wp.func
def vmax(a: wp.vec3, b: wp.vec3):
    return wp.vec3(fmax(a[0], b[0]), fmax(a[1], b[1]), fmax(a[2], b[2]))


# A bin's box is a row of four floats (the fourth unused): one packed min or max a row
@wp.func
def vmin(a: wp.vec4, b: wp.vec4):  # noqa: F811  (an overload for bin rows)
    return wp.vec4(fmin(a[0], b[0]), fmin(a[1], b[1]), fmin(a[2], b[2]), fmin(a[3], b[3]))


@wp.func
def vmax(a: wp.vec4, b: wp.vec4):  # noqa: F811  (an overload for bin rows)
    return wp.vec4(fmax(a[0], b[0]), fmax(a[1], b[1]), fmax(a[2], b[2]), fmax(a[3], b[3]))


@wp.func
def row(v: wp.vec3):
    return wp.vec4(v[0], v[1], v[2], 0.0)


@wp.func
def xyz(r: wp.vec4):
    return wp.vec3(r[0], r[1], r[2])


# bvhlab.build.power_of_two_scale read off the float's bits: e = f 2^x with f in [0.5, 1) has x
# = the biased exponent - 126 (a normal e) or the place of its highest mantissa bit - 148 (a
# subnormal one); s = 2^p, p = clip(-x, -126, 127), is a normal float32, so its bits are p + 127
# shifted into the exponent field. 0.5 where e <= 0 or NaN (numpy takes frexp of 1 there), 1 for
# inf (frexp's exponent 0). Exact, with no libm call (a log2 and a float64 check cost a third
# of a small node's work).
_POW2_SCALE = """
if (!(e > 0.0f)) return 0.5f;
#if defined(__CUDA_ARCH__)
const unsigned int bits = __float_as_uint(e);
#else
unsigned int bits;
__builtin_memcpy(&bits, &e, 4);
#endif
const int biased = (int)(bits >> 23);
if (biased == 255) return 1.0f;
int x = biased - 126;
if (biased == 0) {
#if defined(__CUDA_ARCH__)
    x = (31 - __clz((int)(bits & 0x7fffffu))) - 148;
#else
    x = (31 - __builtin_clz(bits & 0x7fffffu)) - 148;
#endif
}
int p = -x;
p = p < -126 ? -126 : (p > 127 ? 127 : p);
const unsigned int s_bits = (unsigned int)(p + 127) << 23;
#if defined(__CUDA_ARCH__)
return __uint_as_float(s_bits);
#else
float s;
__builtin_memcpy(&s, &s_bits, 4);
return s;
#endif
"""


@wp.func_native(_POW2_SCALE)
def pow2_scale(e: float) -> float: ...


@wp.func
def scaled_area(lo: wp.vec3, hi: wp.vec3, scale: float):
    # bvhlab.core.bvh.box_area in float32 with a scale: max(hi - lo, 0) * scale, then
    # 2 (x y + y z + z x), in that order
    x = fmax(hi[0] - lo[0], 0.0) * scale
    y = fmax(hi[1] - lo[1], 0.0) * scale
    z = fmax(hi[2] - lo[2], 0.0) * scale
    xy = x * y
    yz = y * z
    zx = z * x
    s = xy + yz
    s = s + zx
    return 2.0 * s


@wp.func
def node_bins(count: int, bins: int):
    # bvhlab.binned.choose_split: min(bins, the next power of two >= max(count, 2))
    b = int(2)
    while b < count and b < bins:
        b = b * 2
    return wp.min(b, bins)


@wp.func
def centre(lo: wp.vec3, hi: wp.vec3):
    # bvhlab.build._prim_rows: 0.5 lo + 0.5 hi (float32, box centre)
    a = lo * 0.5
    b = hi * 0.5
    return a + b


@wp.func
def bin_scale(c_lo: float, c_hi: float, nb: int):
    # bvhlab.binned.bin_level: (up, scale); scale 0 on a flat axis (everything in bin 0)
    extent = c_hi - c_lo
    up = fmax(pow2_scale(extent), 1.0)
    scale = float(0.0)
    if extent > 0.0:
        denom = extent * up
        scale = float(nb) / denom
    return wp.vec2(up, scale)


@wp.func
def bin_of(c: float, c_lo: float, us: wp.vec2, nb: int):
    d = c - c_lo
    d = d * us[0]
    d = d * us[1]
    # d >= 0 (c >= c_lo); the max(0) lets the compiler drop the negative-index wrap of every
    # bin access
    return wp.max(wp.min(int(d), nb - 1), 0)


@wp.struct
class Decision:
    axis: int
    plane: int
    n_left: int
    cost: float  # n_L A_L + n_R A_R at the node scale, inf if no plane
    # the two sides' boxes (the union of their bins' boxes): the children's boxes when the plane
    # splits the node, so the partition need not gather them again
    left_lo: wp.vec3
    left_hi: wp.vec3
    right_lo: wp.vec3
    right_hi: wp.vec3


# The plane sweeps of evaluate(): per axis, the left sweep's running counts and box areas, then
# the right sweep's, each plane's cost n_L A_L + n_R A_R (float64, stored as float32), and per
# axis the lowest plane of the least cost. On the host the three axes run side by side, one in
# each lane of clang's vector extensions (the bins are gathered per step: bin j of axes 0, 1 and
# 2 into lanes 0, 1 and 2); each lane does the scalar code's operations in its order, with no
# contraction into fused multiply-adds, so the values are the same bits. A CUDA thread runs the
# axes one after another. Ends with (best_cost, best_axis, best_plane), the first minimum over
# (axis, plane), as np.argmin takes it (cost inf, axis 0, plane 0 when no plane has two non-empty
# sides). The bins are read through BIN_N(k, j) (the count of bin j of axis k), BIN_LO(k, j, q)
# and BIN_HI(k, j, q) (its box), so the same sweeps serve bins kept in two layouts.
_SWEEP_BODY = r"""#if defined(__clang__) && !defined(__CUDA_ARCH__)
typedef float lanes __attribute__((vector_size(16)));
typedef int int_lanes __attribute__((vector_size(16)));
typedef double wide_lanes __attribute__((vector_size(32)));
lanes left_area[M];
int_lanes left_n[M];
const lanes zero = {0.0f, 0.0f, 0.0f, 0.0f};
lanes lo_x = zero + inf, lo_y = zero + inf, lo_z = zero + inf;
lanes hi_x = zero - inf, hi_y = zero - inf, hi_z = zero - inf;
int_lanes n = {0, 0, 0, 0};
#define GATHER(BIN, j, col) (lanes){BIN(0, j, col), BIN(1, j, col), BIN(2, j, col), 0.0f}
#define GROW(j)                                                                     \
    {                                                                              \
        const int_lanes c = {BIN_N(0, j), BIN_N(1, j), BIN_N(2, j), 0};           \
        n = n + c;                                                                  \
        const lanes bx = GATHER(BIN_LO, j, 0), by = GATHER(BIN_LO, j, 1), bz = GATHER(BIN_LO, j, 2); \
        const lanes tx = GATHER(BIN_HI, j, 0), ty = GATHER(BIN_HI, j, 1), tz = GATHER(BIN_HI, j, 2); \
        lo_x = bx < lo_x ? bx : lo_x;                                               \
        lo_y = by < lo_y ? by : lo_y;                                               \
        lo_z = bz < lo_z ? bz : lo_z;                                               \
        hi_x = tx > hi_x ? tx : hi_x;                                               \
        hi_y = ty > hi_y ? ty : hi_y;                                               \
        hi_z = tz > hi_z ? tz : hi_z;                                               \
    }
#define AREA(out)                                                                   \
    {                                                                              \
        lanes x = hi_x - lo_x;                                                      \
        lanes y = hi_y - lo_y;                                                      \
        lanes z = hi_z - lo_z;                                                      \
        x = zero > x ? zero : x;                                                    \
        y = zero > y ? zero : y;                                                    \
        z = zero > z ? zero : z;                                                    \
        x = x * node_scale;                                                         \
        y = y * node_scale;                                                         \
        z = z * node_scale;                                                         \
        const lanes xy = x * y;                                                     \
        const lanes yz = y * z;                                                     \
        const lanes zx = z * x;                                                     \
        lanes sum = xy + yz;                                                        \
        sum = sum + zx;                                                             \
        out = 2.0f * sum;                                                           \
    }
for (int j = 0; j < nb - 1; ++j) {
    GROW(j)
    left_n[j] = n;
    AREA(left_area[j])
}
lo_x = zero + inf; lo_y = zero + inf; lo_z = zero + inf;
hi_x = zero - inf; hi_y = zero - inf; hi_z = zero - inf;
n = (int_lanes){0, 0, 0, 0};
lanes axis_cost = zero + inf;
int_lanes axis_plane = {0, 0, 0, 0};
for (int j = nb - 1; j >= 1; --j) {
    GROW(j)
    const int p = j - 1;
    lanes right_area;
    AREA(right_area)
    const wide_lanes a = __builtin_convertvector(left_n[p], wide_lanes);
    const wide_lanes b = __builtin_convertvector(left_area[p], wide_lanes);
    const wide_lanes cn = __builtin_convertvector(n, wide_lanes);
    const wide_lanes d = __builtin_convertvector(right_area, wide_lanes);
    const wide_lanes left_cost = a * b;
    const wide_lanes right_cost = cn * d;
    const wide_lanes total = left_cost + right_cost;
    lanes c = __builtin_convertvector(total, lanes);
    const int_lanes both = (left_n[p] > 0) & (n > 0);
    c = both ? c : zero + inf;
    const int_lanes keep = c <= axis_cost;  // descending planes: <= keeps the lowest of a tie
    axis_cost = keep ? c : axis_cost;
    axis_plane = keep ? (int_lanes){p, p, p, p} : axis_plane;
}
#undef GATHER
#undef GROW
#undef AREA
float cost[3] = {axis_cost[0], axis_cost[1], axis_cost[2]};
int plane[3] = {axis_plane[0], axis_plane[1], axis_plane[2]};
#else
float cost[3];
int plane[3];
float left_area[M];
int left_n[M];
for (int k = 0; k < 3; ++k) {
    float lo[3] = {inf, inf, inf}, hi[3] = {-inf, -inf, -inf};
    int count = 0;
    for (int pass = 0; pass < 2; ++pass) {
        float axis_cost = inf;
        int axis_plane = 0;
        for (int step = 0; step < nb - 1; ++step) {
            const int j = pass == 0 ? step : nb - 1 - step;
            count += BIN_N(k, j);
            for (int q = 0; q < 3; ++q) {
                lo[q] = BIN_LO(k, j, q) < lo[q] ? BIN_LO(k, j, q) : lo[q];
                hi[q] = BIN_HI(k, j, q) > hi[q] ? BIN_HI(k, j, q) : hi[q];
            }
            float e[3];
            for (int q = 0; q < 3; ++q) {
                const float w = hi[q] - lo[q];
                e[q] = (0.0f > w ? 0.0f : w) * node_scale;
            }
            const float xy = e[0] * e[1];
            const float yz = e[1] * e[2];
            const float zx = e[2] * e[0];
            float sum = xy + yz;
            sum = sum + zx;
            const float area = 2.0f * sum;
            if (pass == 0) {
                left_n[j] = count;
                left_area[j] = area;
                continue;
            }
            const int p = j - 1;
            float c = inf;
            if (left_n[p] > 0 && count > 0) {
                const double left_cost = (double)left_n[p] * (double)left_area[p];
                const double right_cost = (double)count * (double)area;
                c = (float)(left_cost + right_cost);
            }
            if (c <= axis_cost) {
                axis_cost = c;
                axis_plane = p;
            }
        }
        if (pass == 1) {
            cost[k] = axis_cost;
            plane[k] = axis_plane;
        }
        lo[0] = lo[1] = lo[2] = inf;
        hi[0] = hi[1] = hi[2] = -inf;
        count = 0;
    }
}
#endif
// the first minimum over (axis, plane); a flat axis has every plane at inf
float best_cost = inf;
int best_axis = 0, best_plane = 0;
for (int k = 0; k < 3; ++k) {
    if (flat[k] == 0 && cost[k] < best_cost) {
        best_cost = cost[k];
        best_axis = k;
        best_plane = plane[k];
    }
}
"""

_SWEEP_HEADER = (
    "#if defined(__clang__)\n#pragma clang fp contract(off)\n#endif\n"
    f"const int M = {MAX_BINS};\n"
    "const float inf = INFINITY;\n"
)

# bins in warp's bin rows (BIN_COUNTS, BIN_BOXES: row k MAX_BINS + j is bin j of axis k)
_WARP_ROWS = (
    "#define BIN_N(k, j) cnt.c[(k) * M + (j)]\n"
    "#define BIN_LO(k, j, q) blo.data[(k) * M + (j)][q]\n"
    "#define BIN_HI(k, j, q) bhi.data[(k) * M + (j)][q]\n"
)

_SWEEPS = (
    _SWEEP_HEADER + _WARP_ROWS + _SWEEP_BODY + "#undef BIN_N\n#undef BIN_LO\n#undef BIN_HI\n"
    "return wp::vec_t<3, wp::float32>(best_cost, (float)best_axis, (float)best_plane);\n"
)

# bin_items and evaluate over one node of slots first_slot .. first_slot + slots in one native
# function, its bins on its own stack (a warp function takes bin rows by value, a copy of
# 3 MAX_BINS rows into every call). On the host a bin's box is one row of eight floats, the low
# corner and the negated high corner, so a triangle updates a bin with one packed minimum (the
# two are the same values: -max(a, b) = min(-a, -b), exactly, with the same operand kept on a
# tie), and the three bin indices are computed in the lanes of one vector (centre's and
# bin_of's operations, in their order). A CUDA thread bins one axis after another into plain arrays. Then
# the sweeps (_SWEEP_BODY) and evaluate's left count and side boxes of the chosen plane.
# Returns (cost, axis, plane, n_left // 4096, left lo, left hi, right lo, right hi,
# n_left % 4096): every count as floats that hold it exactly.
BIN_NODE_OUT = wp.types.vector(length=17, dtype=wp.float32)

_BIN_SLOTS = r"""#if defined(__clang__) && !defined(__CUDA_ARCH__)
typedef float bin_row __attribute__((vector_size(32)));
typedef float tri_lanes __attribute__((vector_size(16)));
typedef int tri_int_lanes __attribute__((vector_size(16)));
// r < row ? r : row, written to the whole row: clang would store only the lanes that change
// (a masked store), and a load of the same bin by the next triangle cannot take its value from
// a masked store, so it would wait for the store to reach the cache
#if defined(__AVX__)
#define BIN_ROW_MIN(r, row) __builtin_ia32_minps256(r, row)
#else
#define BIN_ROW_MIN(r, row) (r < row ? r : row)
#endif
bin_row rows[3][M];
int counts[3][M];
const bin_row empty_row = {inf, inf, inf, inf, inf, inf, inf, inf};
for (int k = 0; k < 3; ++k) {
    for (int j = 0; j < nb; ++j) {
        rows[k][j] = empty_row;
        counts[k][j] = 0;
    }
}
const tri_lanes half = {0.5f, 0.5f, 0.5f, 0.5f};
const tri_lanes c_low = {c_lo[0], c_lo[1], c_lo[2], 0.0f};
const tri_lanes ups = {up[0], up[1], up[2], 0.0f};
const tri_lanes scales = {scale[0], scale[1], scale[2], 0.0f};
const tri_int_lanes top = {nb - 1, nb - 1, nb - 1, nb - 1};
const tri_int_lanes none = {0, 0, 0, 0};
for (int i = first_slot; i < first_slot + slots; ++i) {
    const wp::vec_t<3, wp::float32> lo = *wp::address(slot_lo, i);
    const wp::vec_t<3, wp::float32> hi = *wp::address(slot_hi, i);
    const tri_lanes l = {lo[0], lo[1], lo[2], 0.0f};
    const tri_lanes h = {hi[0], hi[1], hi[2], 0.0f};
    const tri_lanes a = l * half;
    const tri_lanes b = h * half;
    const tri_lanes c = a + b;
    tri_lanes d = c - c_low;
    d = d * ups;
    d = d * scales;
    tri_int_lanes q = __builtin_convertvector(d, tri_int_lanes);
    q = q < top ? q : top;
    q = q > none ? q : none;
    const bin_row r = {lo[0], lo[1], lo[2], inf, -hi[0], -hi[1], -hi[2], inf};
    for (int k = 0; k < 3; ++k) {
        bin_row& row = rows[k][q[k]];
        row = BIN_ROW_MIN(r, row);
        counts[k][q[k]] += 1;
    }
}
#define BIN_N(k, j) counts[k][j]
#define BIN_LO(k, j, q) rows[k][j][q]
#define BIN_HI(k, j, q) (-rows[k][j][4 + (q)])
#else
float bin_lo[3][M][3], bin_hi[3][M][3];
int counts[3][M];
for (int k = 0; k < 3; ++k) {
    for (int j = 0; j < nb; ++j) {
        counts[k][j] = 0;
        for (int q = 0; q < 3; ++q) {
            bin_lo[k][j][q] = inf;
            bin_hi[k][j][q] = -inf;
        }
    }
}
for (int i = first_slot; i < first_slot + slots; ++i) {
    const wp::vec_t<3, wp::float32> lo = *wp::address(slot_lo, i);
    const wp::vec_t<3, wp::float32> hi = *wp::address(slot_hi, i);
    for (int k = 0; k < 3; ++k) {
        const float a = lo[k] * 0.5f;
        const float b = hi[k] * 0.5f;
        const float c = a + b;
        float d = c - c_lo[k];
        d = d * up[k];
        d = d * scale[k];
        int v = (int)d;
        v = v < nb - 1 ? v : nb - 1;
        v = v > 0 ? v : 0;
        counts[k][v] += 1;
        for (int q = 0; q < 3; ++q) {
            bin_lo[k][v][q] = lo[q] < bin_lo[k][v][q] ? lo[q] : bin_lo[k][v][q];
            bin_hi[k][v][q] = hi[q] > bin_hi[k][v][q] ? hi[q] : bin_hi[k][v][q];
        }
    }
}
#define BIN_N(k, j) counts[k][j]
#define BIN_LO(k, j, q) bin_lo[k][j][q]
#define BIN_HI(k, j, q) bin_hi[k][j][q]
#endif
"""

_BIN_NODE = (
    _SWEEP_HEADER
    + _BIN_SLOTS
    + _SWEEP_BODY
    + r"""int n_left = 0;
float side[4][3] = {{inf, inf, inf}, {-inf, -inf, -inf}, {inf, inf, inf}, {-inf, -inf, -inf}};
for (int j = 0; j < nb; ++j) {
    const int s = j <= best_plane ? 0 : 2;
    if (j <= best_plane) n_left += BIN_N(best_axis, j);
    for (int q = 0; q < 3; ++q) {
        const float l = BIN_LO(best_axis, j, q);
        const float h = BIN_HI(best_axis, j, q);
        side[s][q] = l < side[s][q] ? l : side[s][q];
        side[s + 1][q] = h > side[s + 1][q] ? h : side[s + 1][q];
    }
}
#undef BIN_N
#undef BIN_LO
#undef BIN_HI
wp::vec_t<17, wp::float32> out;
out[0] = best_cost;
out[1] = (float)best_axis;
out[2] = (float)best_plane;
out[3] = (float)(n_left / 4096);
out[16] = (float)(n_left % 4096);
for (int q = 0; q < 3; ++q) {
    out[4 + q] = side[0][q];
    out[7 + q] = side[1][q];
    out[10 + q] = side[2][q];
    out[13 + q] = side[3][q];
}
return out;
"""
)


# bin_items for one item of a big node (one of several): its share of the bins, written to
# rows part of the part arrays for choose_multi to merge. Returns 0.
_BIN_PART = (
    _SWEEP_HEADER
    + _BIN_SLOTS
    + r"""for (int k = 0; k < 3; ++k) {
    for (int j = 0; j < nb; ++j) {
        const int dst = part + k * M + j;
        *wp::address(part_cnt, dst) = BIN_N(k, j);
        *wp::address(part_lo, dst) = wp::vec_t<3, wp::float32>(BIN_LO(k, j, 0), BIN_LO(k, j, 1), BIN_LO(k, j, 2));
        *wp::address(part_hi, dst) = wp::vec_t<3, wp::float32>(BIN_HI(k, j, 0), BIN_HI(k, j, 1), BIN_HI(k, j, 2));
    }
}
#undef BIN_N
#undef BIN_LO
#undef BIN_HI
return 0;
"""
)


@wp.func_native(_BIN_PART)
def bin_part_native(
    slot_lo: wp.array(dtype=wp.vec3),
    slot_hi: wp.array(dtype=wp.vec3),
    first_slot: int,
    slots: int,
    c_lo: wp.vec3,
    up: wp.vec3,
    scale: wp.vec3,
    nb: int,
    part: int,
    part_cnt: wp.array(dtype=int),
    part_lo: wp.array(dtype=wp.vec3),
    part_hi: wp.array(dtype=wp.vec3),
) -> int: ...


@wp.func_native(_BIN_NODE)
def bin_node_native(
    slot_lo: wp.array(dtype=wp.vec3),
    slot_hi: wp.array(dtype=wp.vec3),
    first_slot: int,
    slots: int,
    c_lo: wp.vec3,
    up: wp.vec3,
    scale: wp.vec3,
    nb: int,
    flat: wp.vec3i,
    node_scale: float,
) -> BIN_NODE_OUT: ...


@wp.func
def bin_node(
    slot_lo: wp.array(dtype=wp.vec3),
    slot_hi: wp.array(dtype=wp.vec3),
    first_slot: int,
    slots: int,
    c_lo: wp.vec3,
    c_hi: wp.vec3,
    us0: wp.vec2,
    us1: wp.vec2,
    us2: wp.vec2,
    nb: int,
    node_scale: float,
):
    # the Decision of binning the node's slots (bin_items, then evaluate)
    up = wp.vec3(us0[0], us1[0], us2[0])
    scale = wp.vec3(us0[1], us1[1], us2[1])
    v = bin_node_native(slot_lo, slot_hi, first_slot, slots, c_lo, up, scale, nb,
                        flat_axes(c_lo, c_hi), node_scale)  # fmt: skip
    d = Decision()
    d.cost = v[0]
    d.axis = int(v[1])
    d.plane = int(v[2])
    d.n_left = int(v[3]) * 4096 + int(v[16])
    d.left_lo = wp.vec3(v[4], v[5], v[6])
    d.left_hi = wp.vec3(v[7], v[8], v[9])
    d.right_lo = wp.vec3(v[10], v[11], v[12])
    d.right_hi = wp.vec3(v[13], v[14], v[15])
    return d


@wp.func_native(_SWEEPS)
def plane_sweeps(
    cnt: BIN_COUNTS,
    blo: BIN_BOXES,
    bhi: BIN_BOXES,
    nb: int,
    flat: wp.vec3i,
    node_scale: float,
) -> wp.vec3: ...


@wp.func
def evaluate(
    cnt: BIN_COUNTS,
    blo: BIN_BOXES,
    bhi: BIN_BOXES,
    nb: int,
    flat: wp.vec3i,
    node_scale: float,
):
    # bvhlab.binned._choose_uniform over one node: the left and right sweeps per axis, then the
    # first minimum over (axis, plane) in axis-major order, as np.argmin (plane_sweeps)
    swept = plane_sweeps(cnt, blo, bhi, nb, flat, node_scale)
    best = Decision()
    best.cost = swept[0]
    best.axis = int(swept[1])
    best.plane = int(swept[2])
    # n_left of the chosen plane (also when nothing beats inf: plane 0 of axis 0, as argmin) and
    # both sides' boxes (min and max are exact, so the order of the bins does not matter)
    base = best.axis * MAXB
    n = int(0)
    llo = wp.vec4(INF)
    lhi = wp.vec4(-INF)
    rlo = wp.vec4(INF)
    rhi = wp.vec4(-INF)
    for j in range(nb):
        if j <= best.plane:
            n += cnt[base + j]
            llo = vmin(llo, blo[base + j])
            lhi = vmax(lhi, bhi[base + j])
        else:
            rlo = vmin(rlo, blo[base + j])
            rhi = vmax(rhi, bhi[base + j])
    best.n_left = n
    best.left_lo = xyz(llo)
    best.left_hi = xyz(lhi)
    best.right_lo = xyz(rlo)
    best.right_hi = xyz(rhi)
    return best


@wp.func
def pair_decision(
    lo_a: wp.vec3,
    hi_a: wp.vec3,
    lo_b: wp.vec3,
    hi_b: wp.vec3,
    c_lo: wp.vec3,
    c_hi: wp.vec3,
    us0: wp.vec2,
    us1: wp.vec2,
    us2: wp.vec2,
    node_scale: float,
):
    # evaluate() for a node of two triangles (two bins a axis, one plane): the plane of an axis
    # splits the pair when they fall in different bins (always on an axis that is not flat),
    # costing the two boxes' areas; every such axis gives the same pair of sides, so the same
    # cost, and the first wins. Same values as binning the pair, without the bin rows.
    ca = centre(lo_a, hi_a)
    cb = centre(lo_b, hi_b)
    best = Decision()
    best.axis = 0
    best.plane = 0
    best.cost = INF
    a_left = int(1)  # bins of axis 0 (where nothing splits: plane 0 of axis 0, as argmin)
    b_left = int(1)
    for kk in range(3):
        k = 2 - kk  # the lowest splitting axis is kept: descending, each one overwrites
        us = us0
        if k == 1:
            us = us1
        elif k == 2:
            us = us2
        if c_hi[k] - c_lo[k] > 0.0:
            ba = bin_of(ca[k], c_lo[k], us, 2)
            bb = bin_of(cb[k], c_lo[k], us, 2)
            if ba != bb:
                best.axis = k
                a_left = int(ba == 0)
                b_left = int(bb == 0)
    if a_left != b_left:
        l_lo = lo_a
        l_hi = hi_a
        r_lo = lo_b
        r_hi = hi_b
        if b_left == 1:
            l_lo = lo_b
            l_hi = hi_b
            r_lo = lo_a
            r_hi = hi_a
        left_a = scaled_area(l_lo, l_hi, node_scale)
        right_a = scaled_area(r_lo, r_hi, node_scale)
        best.cost = wp.float32(wp.float64(left_a) + wp.float64(right_a))  # 1 A_L + 1 A_R
        best.n_left = 1
        best.left_lo = l_lo
        best.left_hi = l_hi
        best.right_lo = r_lo
        best.right_hi = r_hi
    else:  # every axis flat: both in bin 0, the leaf test then sees an infinite cost
        best.n_left = 2
        best.left_lo = vmin(lo_a, lo_b)
        best.left_hi = vmax(hi_a, hi_b)
        best.right_lo = wp.vec3(INF)
        best.right_hi = wp.vec3(-INF)
    return best


@wp.func
def few_decision(
    lo0: wp.vec3, hi0: wp.vec3, lo1: wp.vec3, hi1: wp.vec3,
    lo2: wp.vec3, hi2: wp.vec3, lo3: wp.vec3, hi3: wp.vec3,
    count: int,
    c_lo: wp.vec3,
    c_hi: wp.vec3,
    us0: wp.vec2,
    us1: wp.vec2,
    us2: wp.vec2,
    node_scale: float,
):  # fmt: skip
    # evaluate() for a node of three or four triangles in four bins a axis: each plane's sides
    # taken from the triangles' bins directly (the union of a side's triangles is the union of
    # its bins, exactly: min and max of boxes free of -0.0 do not depend on the order); planes
    # in (axis, plane) order, the first minimum kept, as the sweeps and argmin keep it
    four = count == 4
    c0 = centre(lo0, hi0)
    c1 = centre(lo1, hi1)
    c2 = centre(lo2, hi2)
    c3 = centre(lo3, hi3)
    best = Decision()
    best.axis = 0
    best.plane = 0
    best.cost = INF
    # nothing splits (every axis flat): all in bin 0 of axis 0, the leaf test sees inf
    best.n_left = count
    u_lo = vmin(vmin(lo0, lo1), lo2)
    u_hi = vmax(vmax(hi0, hi1), hi2)
    if four:
        u_lo = vmin(u_lo, lo3)
        u_hi = vmax(u_hi, hi3)
    best.left_lo = u_lo
    best.left_hi = u_hi
    best.right_lo = wp.vec3(INF)
    best.right_hi = wp.vec3(-INF)
    for k in range(3):
        if c_hi[k] - c_lo[k] > 0.0:
            us = us0
            if k == 1:
                us = us1
            elif k == 2:
                us = us2
            b0 = bin_of(c0[k], c_lo[k], us, 4)
            b1 = bin_of(c1[k], c_lo[k], us, 4)
            b2 = bin_of(c2[k], c_lo[k], us, 4)
            b3 = bin_of(c3[k], c_lo[k], us, 4)
            for p in range(3):
                n = int(b0 <= p) + int(b1 <= p) + int(b2 <= p)
                if four:
                    n += int(b3 <= p)
                if n > 0 and n < count:
                    l_lo = wp.vec3(INF)
                    l_hi = wp.vec3(-INF)
                    r_lo = wp.vec3(INF)
                    r_hi = wp.vec3(-INF)
                    if b0 <= p:
                        l_lo = lo0
                        l_hi = hi0
                    else:
                        r_lo = lo0
                        r_hi = hi0
                    if b1 <= p:
                        l_lo = vmin(l_lo, lo1)
                        l_hi = vmax(l_hi, hi1)
                    else:
                        r_lo = vmin(r_lo, lo1)
                        r_hi = vmax(r_hi, hi1)
                    if b2 <= p:
                        l_lo = vmin(l_lo, lo2)
                        l_hi = vmax(l_hi, hi2)
                    else:
                        r_lo = vmin(r_lo, lo2)
                        r_hi = vmax(r_hi, hi2)
                    if four:
                        if b3 <= p:
                            l_lo = vmin(l_lo, lo3)
                            l_hi = vmax(l_hi, hi3)
                        else:
                            r_lo = vmin(r_lo, lo3)
                            r_hi = vmax(r_hi, hi3)
                    left_a = scaled_area(l_lo, l_hi, node_scale)
                    right_a = scaled_area(r_lo, r_hi, node_scale)
                    c = wp.float32(
                        wp.float64(n) * wp.float64(left_a)
                        + wp.float64(count - n) * wp.float64(right_a)
                    )
                    if c < best.cost:
                        best.cost = c
                        best.axis = k
                        best.plane = p
                        best.n_left = n
                        best.left_lo = l_lo
                        best.left_hi = l_hi
                        best.right_lo = r_lo
                        best.right_hi = r_hi
    return best


@wp.func
def flat_axes(c_lo: wp.vec3, c_hi: wp.vec3):
    f = wp.vec3i(0)
    for k in range(3):
        if not (c_hi[k] - c_lo[k] > 0.0):
            f[k] = 1
    return f


@wp.func
def node_scale_of(lo: wp.vec3, hi: wp.vec3):
    # bvhlab.build.extent_scale of the node box
    e = hi - lo
    return pow2_scale(fmax(fmax(e[0], e[1]), e[2]))


@wp.func
def split_wins(
    d: Decision, lo: wp.vec3, hi: wp.vec3, scale: float, count: int, c_trav: float, c_int: float
):
    # bvhlab.binned._choose_uniform's test: c_trav A + c_int cost < c_int n A, the left side in
    # float32 and the right in float64 (numpy's promotion of the int64 count)
    area = scaled_area(lo, hi, scale)
    a = c_trav * area
    b = c_int * d.cost
    left = a + b
    right = wp.float64(c_int) * wp.float64(count)
    right = right * wp.float64(area)
    return wp.float64(left) < right


@wp.func
def few_slots_decision(
    slot_lo: wp.array(dtype=wp.vec3),
    slot_hi: wp.array(dtype=wp.vec3),
    f: int,
    count: int,
    c_lo: wp.vec3,
    c_hi: wp.vec3,
    us0: wp.vec2,
    us1: wp.vec2,
    us2: wp.vec2,
    scale: float,
):
    # the decision of a node of two triangles (pair_decision) or of three or four in four bins
    # (few_decision) whose slots start at f, without bin rows
    if count == 2:
        return pair_decision(slot_lo[f], slot_hi[f], slot_lo[f + 1], slot_hi[f + 1], c_lo, c_hi,
                             us0, us1, us2, scale)  # fmt: skip
    last = f + count - 1  # the fourth box is read only for four triangles
    return few_decision(slot_lo[f], slot_hi[f], slot_lo[f + 1], slot_hi[f + 1], slot_lo[f + 2],
                        slot_hi[f + 2], slot_lo[last], slot_hi[last], count, c_lo, c_hi, us0, us1,
                        us2, scale)  # fmt: skip


@wp.func
def limited_split(split_won: int, n_left: int, count: int, splits_left: int):
    # bvhlab.build._enforce_limits on a node whose plane would put n_left of its count slots on
    # the left: (0 leaf, 1 split by the plane, 2 halved by slot order; the left count)
    split = int(0)
    left = int(0)
    if splits_left > 0:
        left = n_left
        split = split_won
        if left < 1 or left >= count:
            split = 0
        child_limit = LEAF_CAP << wp.min(splits_left - 1, 26)
        biggest = wp.max(left, count - left)
        if (split == 0 and count > LEAF_CAP) or (split != 0 and biggest > child_limit):
            split = 2
            left = count / 2
    return wp.vec2i(split, left)


@wp.kernel
def item_bounds(
    offset: int,
    item_begin: wp.array(dtype=int),
    item_end: wp.array(dtype=int),
    slot_lo: wp.array(dtype=wp.vec3),
    slot_hi: wp.array(dtype=wp.vec3),
    part_bounds: wp.array(dtype=wp.vec3),  # 4 per item: box lo, hi, centroid lo, hi
):
    # the root's box and centroid bounds, per item (then summed by merge_root_bounds)
    i = wp.tid() + offset
    blo = wp.vec3(INF)
    bhi = wp.vec3(-INF)
    clo = wp.vec3(INF)
    chi = wp.vec3(-INF)
    for s in range(item_begin[i], item_end[i]):
        lo = slot_lo[s]
        hi = slot_hi[s]
        c = centre(lo, hi)
        blo = vmin(blo, lo)
        bhi = vmax(bhi, hi)
        clo = vmin(clo, c)
        chi = vmax(chi, c)
    part_bounds[4 * i + 0] = blo
    part_bounds[4 * i + 1] = bhi
    part_bounds[4 * i + 2] = clo
    part_bounds[4 * i + 3] = chi


@wp.kernel
def merge_root_bounds(
    items: int,
    part_bounds: wp.array(dtype=wp.vec3),
    node_lo: wp.array(dtype=wp.vec3),
    node_hi: wp.array(dtype=wp.vec3),
    cen_lo: wp.array(dtype=wp.vec3),
    cen_hi: wp.array(dtype=wp.vec3),
):
    blo = wp.vec3(INF)
    bhi = wp.vec3(-INF)
    clo = wp.vec3(INF)
    chi = wp.vec3(-INF)
    for i in range(items):
        blo = vmin(blo, part_bounds[4 * i + 0])
        bhi = vmax(bhi, part_bounds[4 * i + 1])
        clo = vmin(clo, part_bounds[4 * i + 2])
        chi = vmax(chi, part_bounds[4 * i + 3])
    node_lo[0] = blo
    node_hi[0] = bhi
    cen_lo[0] = clo
    cen_hi[0] = chi


@wp.kernel
def prim_boxes(
    offset: int,
    rows: int,
    corners: wp.array(dtype=wp.vec3),
    slot_lo: wp.array(dtype=wp.vec3),
    slot_hi: wp.array(dtype=wp.vec3),
    slot_prim: wp.array(dtype=int),
):
    # bvhlab.build._prim_rows: each triangle's box from its three corners (the first three of
    # its ``rows`` rows: a triangle record may hold more after them)
    i = wp.tid() + offset
    a = corners[rows * i]
    b = corners[rows * i + 1]
    c = corners[rows * i + 2]
    # + 0 turns -0.0 into +0.0, as bvhlab.build._prim_rows does (equal zeros in any order)
    zero = wp.vec3(0.0)
    slot_lo[i] = vmin(vmin(a, b), c) + zero
    slot_hi[i] = vmax(vmax(a, b), c) + zero
    slot_prim[i] = i


@wp.kernel
def bin_items(
    offset: int,
    n_items: int,
    per_thread: int,
    bins: int,
    c_trav: float,
    c_int: float,
    item_node: wp.array(dtype=int),
    item_begin: wp.array(dtype=int),
    item_end: wp.array(dtype=int),
    item_multi: wp.array(dtype=int),
    node_count: wp.array(dtype=int),
    node_lo: wp.array(dtype=wp.vec3),
    node_hi: wp.array(dtype=wp.vec3),
    cen_lo: wp.array(dtype=wp.vec3),
    cen_hi: wp.array(dtype=wp.vec3),
    slot_lo: wp.array(dtype=wp.vec3),
    slot_hi: wp.array(dtype=wp.vec3),
    part_cnt: wp.array(dtype=int),
    part_lo: wp.array(dtype=wp.vec3),
    part_hi: wp.array(dtype=wp.vec3),
    decision: wp.array(dtype=Decision),
    wins: wp.array(dtype=int),
    node_first: wp.array(dtype=int),
    node_up: wp.array(dtype=wp.vec3),
    node_bin_scale: wp.array(dtype=wp.vec3),
):
    # a thread takes per_thread consecutive items (one on CUDA)
    first_item = (wp.tid() + offset) * per_thread
    for i in range(first_item, wp.min(first_item + per_thread, n_items)):
        s = item_node[i]
        count = node_count[s]
        nb = node_bins(count, bins)
        c_lo = cen_lo[s]
        c_hi = cen_hi[s]
        us0 = bin_scale(c_lo[0], c_hi[0], nb)
        us1 = bin_scale(c_lo[1], c_hi[1], nb)
        us2 = bin_scale(c_lo[2], c_hi[2], nb)
        if item_begin[i] == node_first[s]:  # one item per node keeps the scales for the partition
            node_up[s] = wp.vec3(us0[0], us1[0], us2[0])
            node_bin_scale[s] = wp.vec3(us0[1], us1[1], us2[1])
        # the shortcuts below take a node of one item (one of several items, possible with a
        # tiny chunk, bins its share and the merged bins decide)
        multi = item_multi[i]
        if multi < 0:
            # nodes of two, three or four triangles (four bins) decide without bin rows, bigger
            # ones bin on bin_node's own stack
            lo = node_lo[s]
            hi = node_hi[s]
            scale = node_scale_of(lo, hi)
            d = Decision()
            if count == 2 or (count <= 4 and nb == 4):
                d = few_slots_decision(slot_lo, slot_hi, item_begin[i], count, c_lo, c_hi, us0,
                                       us1, us2, scale)  # fmt: skip
            else:
                d = bin_node(slot_lo, slot_hi, item_begin[i], count, c_lo, c_hi, us0, us1, us2,
                             nb, scale)  # fmt: skip
            decision[s] = d
            wins[s] = int(split_wins(d, lo, hi, scale, count, c_trav, c_int))
            continue
        # one of several items of a big node: its share of the bins, merged by choose_multi
        bin_part_native(slot_lo, slot_hi, item_begin[i], item_end[i] - item_begin[i], c_lo,
                        wp.vec3(us0[0], us1[0], us2[0]), wp.vec3(us0[1], us1[1], us2[1]), nb,
                        multi * 3 * MAXB, part_cnt, part_lo, part_hi)  # fmt: skip


@wp.kernel
def choose_multi(
    offset: int,
    bins: int,
    c_trav: float,
    c_int: float,
    node_count: wp.array(dtype=int),
    node_item0: wp.array(dtype=int),
    node_items: wp.array(dtype=int),
    item_multi: wp.array(dtype=int),
    node_lo: wp.array(dtype=wp.vec3),
    node_hi: wp.array(dtype=wp.vec3),
    cen_lo: wp.array(dtype=wp.vec3),
    cen_hi: wp.array(dtype=wp.vec3),
    part_cnt: wp.array(dtype=int),
    part_lo: wp.array(dtype=wp.vec3),
    part_hi: wp.array(dtype=wp.vec3),
    decision: wp.array(dtype=Decision),
    wins: wp.array(dtype=int),
    item_left: wp.array(dtype=int),
):
    s = wp.tid() + offset
    n_items = node_items[s]
    if n_items < 2:
        return
    count = node_count[s]
    nb = node_bins(count, bins)
    first_item = node_item0[s]
    cnt = BIN_COUNTS()  # zeros
    blo = BIN_BOXES(INF)  # every bin an empty box
    bhi = BIN_BOXES(-INF)
    for it in range(first_item, first_item + n_items):
        base = item_multi[it] * 3 * MAXB
        for k in range(3):
            for j in range(nb):
                src = k * MAXB + j
                cnt[src] += part_cnt[base + src]
                blo[src] = vmin(blo[src], row(part_lo[base + src]))
                bhi[src] = vmax(bhi[src], row(part_hi[base + src]))
    lo = node_lo[s]
    hi = node_hi[s]
    scale = node_scale_of(lo, hi)
    d = evaluate(cnt, blo, bhi, nb, flat_axes(cen_lo[s], cen_hi[s]), scale)
    decision[s] = d
    wins[s] = int(split_wins(d, lo, hi, scale, count, c_trav, c_int))
    # each item's lefts before it: its slots' rank among the node's lefts starts there
    run = int(0)
    for it in range(first_item, first_item + n_items):
        item_left[it] = run
        base = item_multi[it] * 3 * MAXB + d.axis * MAXB
        for j in range(d.plane + 1):
            run += part_cnt[base + j]


@wp.kernel
def plan_nodes(
    offset: int,
    splits_left: int,
    chunk: int,
    node_count: wp.array(dtype=int),
    node_id: wp.array(dtype=int),
    node_out: wp.array(dtype=int),
    node_lo: wp.array(dtype=wp.vec3),
    node_hi: wp.array(dtype=wp.vec3),
    decision: wp.array(dtype=Decision),
    wins: wp.array(dtype=int),
    final_split: wp.array(dtype=int),  # 0 leaf, 1 split by the plane, 2 halved by slot order
    final_left: wp.array(dtype=int),
    plan: wp.array(dtype=PLAN),
    nodes: wp.array(dtype=Node),
):
    # bvhlab.build._enforce_limits, and the node's own record
    s = wp.tid() + offset
    count = node_count[s]
    split = int(0)
    n_left = int(0)
    if splits_left > 0:
        limited = limited_split(wins[s], decision[s].n_left, count, splits_left)
        split = limited[0]
        n_left = limited[1]
    final_split[s] = split
    final_left[s] = n_left
    rec = Node()
    rec.aabb_min = node_lo[s]
    rec.aabb_max = node_hi[s]
    p = PLAN()
    if split == 0:
        rec.left_first = wp.uint32(node_out[s])
        rec.tri_count = wp.uint32(count)
    else:
        rec.left_first = wp.uint32(0)  # the children's id: emit_children
        rec.tri_count = wp.uint32(0)
        p[PLAN_SPLIT] = 1
        for side in range(2):
            c = n_left
            if side == 1:
                c = count - n_left
            if c > 1:
                items = (c + chunk - 1) / chunk
                p[PLAN_NODES] += 1
                p[PLAN_SLOTS] += c
                p[PLAN_ITEMS] += items
                if items > 1:
                    p[PLAN_MULTI] += items
    nodes[node_id[s]] = rec
    plan[s] = p


@wp.kernel
def emit_children(
    offset: int,
    chunk: int,
    next_free: int,
    node_count: wp.array(dtype=int),
    node_id: wp.array(dtype=int),
    node_out: wp.array(dtype=int),
    final_split: wp.array(dtype=int),
    final_left: wp.array(dtype=int),
    plan: wp.array(dtype=PLAN),
    plan_end: wp.array(dtype=PLAN),  # the inclusive scan of plan
    child_next: wp.array(dtype=wp.vec2i),  # next-level index of each child, -1 if a leaf
    nodes: wp.array(dtype=Node),
    next_first: wp.array(dtype=int),
    next_count: wp.array(dtype=int),
    next_id: wp.array(dtype=int),
    next_out: wp.array(dtype=int),
    next_item0: wp.array(dtype=int),
    next_items: wp.array(dtype=int),
    item_node: wp.array(dtype=int),
    item_begin: wp.array(dtype=int),
    item_end: wp.array(dtype=int),
    item_multi: wp.array(dtype=int),
):
    s = wp.tid() + offset
    cn = wp.vec2i(-1, -1)
    if final_split[s] != 0:
        before = plan_end[s] - plan[s]  # exclusive offsets
        first_id = next_free + 2 * before[PLAN_SPLIT]
        nodes[node_id[s]].left_first = wp.uint32(first_id)
        count = node_count[s]
        n_left = final_left[s]
        node_idx = before[PLAN_NODES]
        slot = before[PLAN_SLOTS]
        item = before[PLAN_ITEMS]
        multi = before[PLAN_MULTI]
        for side in range(2):
            c = n_left
            out = node_out[s]
            if side == 1:
                c = count - n_left
                out = out + n_left
            if c > 1:
                items = (c + chunk - 1) / chunk
                next_first[node_idx] = slot
                next_count[node_idx] = c
                next_id[node_idx] = first_id + side
                next_out[node_idx] = out
                next_item0[node_idx] = item
                next_items[node_idx] = items
                for t in range(items):
                    item_node[item + t] = node_idx
                    item_begin[item + t] = slot + t * chunk
                    item_end[item + t] = wp.min(slot + (t + 1) * chunk, slot + c)
                    if items > 1:
                        item_multi[item + t] = multi + t
                    else:
                        item_multi[item + t] = -1
                cn[side] = node_idx
                node_idx += 1
                slot += c
                item += items
                if items > 1:
                    multi += items
    child_next[s] = cn


@wp.kernel
def partition_items(
    offset: int,
    bins: int,
    next_free: int,
    item_node: wp.array(dtype=int),
    item_begin: wp.array(dtype=int),
    item_end: wp.array(dtype=int),
    item_multi: wp.array(dtype=int),
    item_left: wp.array(dtype=int),
    node_first: wp.array(dtype=int),
    node_count: wp.array(dtype=int),
    node_out: wp.array(dtype=int),
    cen_lo: wp.array(dtype=wp.vec3),
    node_up: wp.array(dtype=wp.vec3),
    node_bin_scale: wp.array(dtype=wp.vec3),
    decision: wp.array(dtype=Decision),
    final_split: wp.array(dtype=int),
    final_left: wp.array(dtype=int),
    plan: wp.array(dtype=PLAN),
    plan_end: wp.array(dtype=PLAN),
    child_next: wp.array(dtype=wp.vec2i),
    next_first: wp.array(dtype=int),
    slot_lo: wp.array(dtype=wp.vec3),
    slot_hi: wp.array(dtype=wp.vec3),
    slot_prim: wp.array(dtype=int),
    out_lo: wp.array(dtype=wp.vec3),
    out_hi: wp.array(dtype=wp.vec3),
    out_prim: wp.array(dtype=int),
    tri_index: wp.array(dtype=int),
    nodes: wp.array(dtype=Node),
    next_lo: wp.array(dtype=wp.vec3),
    next_hi: wp.array(dtype=wp.vec3),
    next_cen_lo: wp.array(dtype=wp.vec3),
    next_cen_hi: wp.array(dtype=wp.vec3),
    part_bounds: wp.array(dtype=wp.vec3),  # 8 per multi item: (box lo, hi, cen lo, hi) x side
):
    # bvhlab.build._partition: a stable partition (lefts in slot order, then rights)
    i = wp.tid() + offset
    s = item_node[i]
    first = node_first[s]
    count = node_count[s]
    begin = item_begin[i]
    end = item_end[i]
    split = final_split[s]
    if split == 0:  # a leaf: its triangles go to tri_index in slot order
        out = node_out[s] - first
        for slot in range(begin, end):
            tri_index[out + slot] = slot_prim[slot]
        return
    n_left = final_left[s]
    multi = item_multi[i]
    lefts_before = int(0)
    if split == 2:
        lefts_before = wp.min(begin - first, n_left)
    elif multi >= 0:
        lefts_before = item_left[i]
    rights_before = (begin - first) - lefts_before
    cn = child_next[s]
    before = plan_end[s] - plan[s]
    first_id = next_free + 2 * before[PLAN_SPLIT]
    left_out = node_out[s]
    right_out = left_out + n_left
    left_cursor = int(0)
    right_cursor = int(0)
    if cn[0] >= 0:
        left_cursor = next_first[cn[0]] + lefts_before
    if cn[1] >= 0:
        right_cursor = next_first[cn[1]] + rights_before
    d = decision[s]
    axis = d.axis
    nb = node_bins(count, bins)
    c_lo = cen_lo[s]
    us = wp.vec2(node_up[s][axis], node_bin_scale[s][axis])
    box_lo0 = wp.vec3(INF)
    box_hi0 = wp.vec3(-INF)
    cen_lo0 = wp.vec3(INF)
    cen_hi0 = wp.vec3(-INF)
    box_lo1 = wp.vec3(INF)
    box_hi1 = wp.vec3(-INF)
    cen_lo1 = wp.vec3(INF)
    cen_hi1 = wp.vec3(-INF)
    for slot in range(begin, end):
        lo = slot_lo[slot]
        hi = slot_hi[slot]
        prim = slot_prim[slot]
        c = centre(lo, hi)
        left = bool(False)
        if split == 2:
            left = slot - first < n_left
        else:
            left = bin_of(c[axis], c_lo[axis], us, nb) <= d.plane
        if left:
            if split == 2:  # a plane's children take their boxes from its bins (decision)
                box_lo0 = vmin(box_lo0, lo)
                box_hi0 = vmax(box_hi0, hi)
            cen_lo0 = vmin(cen_lo0, c)
            cen_hi0 = vmax(cen_hi0, c)
            if cn[0] >= 0:
                out_lo[left_cursor] = lo
                out_hi[left_cursor] = hi
                out_prim[left_cursor] = prim
                left_cursor += 1
            else:  # a one-triangle child: a leaf now
                tri_index[left_out] = prim
                rec = Node()
                rec.aabb_min = lo
                rec.aabb_max = hi
                rec.left_first = wp.uint32(left_out)
                rec.tri_count = wp.uint32(1)
                nodes[first_id] = rec
        else:
            if split == 2:
                box_lo1 = vmin(box_lo1, lo)
                box_hi1 = vmax(box_hi1, hi)
            cen_lo1 = vmin(cen_lo1, c)
            cen_hi1 = vmax(cen_hi1, c)
            if cn[1] >= 0:
                out_lo[right_cursor] = lo
                out_hi[right_cursor] = hi
                out_prim[right_cursor] = prim
                right_cursor += 1
            else:
                tri_index[right_out] = prim
                rec = Node()
                rec.aabb_min = lo
                rec.aabb_max = hi
                rec.left_first = wp.uint32(right_out)
                rec.tri_count = wp.uint32(1)
                nodes[first_id + 1] = rec
    if split == 1:
        box_lo0 = d.left_lo
        box_hi0 = d.left_hi
        box_lo1 = d.right_lo
        box_hi1 = d.right_hi
    if multi >= 0:
        base = 8 * multi
        part_bounds[base + 0] = box_lo0
        part_bounds[base + 1] = box_hi0
        part_bounds[base + 2] = cen_lo0
        part_bounds[base + 3] = cen_hi0
        part_bounds[base + 4] = box_lo1
        part_bounds[base + 5] = box_hi1
        part_bounds[base + 6] = cen_lo1
        part_bounds[base + 7] = cen_hi1
    else:
        if cn[0] >= 0:
            next_lo[cn[0]] = box_lo0
            next_hi[cn[0]] = box_hi0
            next_cen_lo[cn[0]] = cen_lo0
            next_cen_hi[cn[0]] = cen_hi0
        if cn[1] >= 0:
            next_lo[cn[1]] = box_lo1
            next_hi[cn[1]] = box_hi1
            next_cen_lo[cn[1]] = cen_lo1
            next_cen_hi[cn[1]] = cen_hi1


@wp.kernel
def merge_child_bounds(
    offset: int,
    node_item0: wp.array(dtype=int),
    node_items: wp.array(dtype=int),
    item_multi: wp.array(dtype=int),
    final_split: wp.array(dtype=int),
    child_next: wp.array(dtype=wp.vec2i),
    part_bounds: wp.array(dtype=wp.vec3),
    next_lo: wp.array(dtype=wp.vec3),
    next_hi: wp.array(dtype=wp.vec3),
    next_cen_lo: wp.array(dtype=wp.vec3),
    next_cen_hi: wp.array(dtype=wp.vec3),
):
    s = wp.tid() + offset
    n_items = node_items[s]
    if n_items < 2 or final_split[s] == 0:
        return
    cn = child_next[s]
    first_item = node_item0[s]
    for side in range(2):
        if cn[side] >= 0:
            blo = wp.vec3(INF)
            bhi = wp.vec3(-INF)
            clo = wp.vec3(INF)
            chi = wp.vec3(-INF)
            for it in range(first_item, first_item + n_items):
                base = 8 * item_multi[it] + 4 * side
                blo = vmin(blo, part_bounds[base + 0])
                bhi = vmax(bhi, part_bounds[base + 1])
                clo = vmin(clo, part_bounds[base + 2])
                chi = vmax(chi, part_bounds[base + 3])
            next_lo[cn[side]] = blo
            next_hi[cn[side]] = bhi
            next_cen_lo[cn[side]] = clo
            next_cen_hi[cn[side]] = chi


# ---------------------------------------------------------------------------------------------
# Finishing subtrees: once every node of a level is small, one thread builds each node's whole
# subtree, depth first, in its own slots (which stay in its core's caches), instead of one round
# of launches per level over every node. The decisions, the partition and the records are the
# level kernels' (the same funcs, in the same order); only the node ids differ in how they are
# found. A level-by-level build numbers the children of a level's split nodes in pairs, in the
# order of the level, and that order is subtree by subtree, then within a subtree breadth first,
# which is the order of a depth-first walk (left first) among the nodes of one depth. So each
# thread counts its split nodes per depth and ranks them in its walk; a scan over
# (depth, subtree) then turns (depth, rank) into the id the level-by-level build gives.
# ---------------------------------------------------------------------------------------------

#: The deepest a subtree may reach below its root (a tree is at most MAX_TREE_DEPTH levels).
FINISH_STACK = 64


@wp.kernel
def finish_subtrees(
    offset: int,
    bins: int,
    c_trav: float,
    c_int: float,
    root_depth: int,
    max_depth: int,
    n: int,
    subtrees: int,
    node_first: wp.array(dtype=int),
    node_count: wp.array(dtype=int),
    node_out: wp.array(dtype=int),
    node_lo: wp.array(dtype=wp.vec3),
    node_hi: wp.array(dtype=wp.vec3),
    cen_lo: wp.array(dtype=wp.vec3),
    cen_hi: wp.array(dtype=wp.vec3),
    slot_lo: wp.array(dtype=wp.vec3),  # both slot buffers, buffer b at b * n
    slot_hi: wp.array(dtype=wp.vec3),
    slot_prim: wp.array(dtype=int),
    tri_index: wp.array(dtype=int),
    rec_nodes: wp.array(dtype=Node),  # a subtree's records from 2 * node_first
    rec_key: wp.array(dtype=wp.vec2i),  # (2 parent rank + side, parent depth); -1: the root
    rec_total: wp.array(dtype=int),
    rec_levels: wp.array(dtype=int),  # the subtree's depth in levels of nodes of 2+ slots
    split_count: wp.array(dtype=int),  # [depth * subtrees + subtree], zeroed before
):
    sub = wp.tid() + offset
    # the walk's stack of right children still to build
    st_first = wp.zeros(shape=FINISH_STACK, dtype=int)
    st_count = wp.zeros(shape=FINISH_STACK, dtype=int)
    st_out = wp.zeros(shape=FINISH_STACK, dtype=int)
    st_depth = wp.zeros(shape=FINISH_STACK, dtype=int)
    st_key = wp.zeros(shape=FINISH_STACK, dtype=int)
    st_lo = wp.zeros(shape=FINISH_STACK, dtype=wp.vec3)
    st_hi = wp.zeros(shape=FINISH_STACK, dtype=wp.vec3)
    st_clo = wp.zeros(shape=FINISH_STACK, dtype=wp.vec3)
    st_chi = wp.zeros(shape=FINISH_STACK, dtype=wp.vec3)
    ranks = wp.zeros(shape=FINISH_STACK, dtype=int)  # split nodes so far, per depth
    base = 2 * node_first[sub]
    n_rec = int(0)
    levels = int(0)
    top = int(0)
    # the node being built
    first = node_first[sub]
    count = node_count[sub]
    out = node_out[sub]
    depth = int(0)
    key = int(-1)
    lo = node_lo[sub]
    hi = node_hi[sub]
    c_lo = cen_lo[sub]
    c_hi = cen_hi[sub]
    while first >= 0:  # a loop over the subtree's nodes of two or more slots
        levels = wp.max(levels, depth + 1)
        src = ((root_depth + depth) % 2) * n
        dst = n - src
        splits_left = max_depth - 1 - (root_depth + depth)
        d = Decision()
        split = int(0)
        n_left = int(0)
        nb = node_bins(count, bins)
        us0 = wp.vec2(0.0)
        us1 = wp.vec2(0.0)
        us2 = wp.vec2(0.0)
        if splits_left > 0:
            # bin_items for a node of one item
            us0 = bin_scale(c_lo[0], c_hi[0], nb)
            us1 = bin_scale(c_lo[1], c_hi[1], nb)
            us2 = bin_scale(c_lo[2], c_hi[2], nb)
            scale = node_scale_of(lo, hi)
            f = src + first
            if count == 2 or (count <= 4 and nb == 4):
                d = few_slots_decision(slot_lo, slot_hi, f, count, c_lo, c_hi, us0, us1, us2,
                                       scale)  # fmt: skip
            else:
                d = bin_node(slot_lo, slot_hi, f, count, c_lo, c_hi, us0, us1, us2, nb, scale)
            # plan_nodes: the engine's limits
            won = int(split_wins(d, lo, hi, scale, count, c_trav, c_int))
            limited = limited_split(won, d.n_left, count, splits_left)
            split = limited[0]
            n_left = limited[1]
        rec = Node()
        rec.aabb_min = lo
        rec.aabb_max = hi
        next_first = int(-1)
        next_key = int(0)
        if split == 0:  # a leaf: its triangles go to tri_index in slot order
            rec.left_first = wp.uint32(out)
            rec.tri_count = wp.uint32(count)
            for k in range(count):
                tri_index[out + k] = slot_prim[src + first + k]
        else:
            rank = ranks[depth]
            ranks[depth] = rank + 1
            rec.left_first = wp.uint32(rank)  # the children's id: place_subtrees
            rec.tri_count = wp.uint32(0)
            # partition_items for a node of one item: lefts in slot order, then rights
            axis = d.axis
            us = us0
            if axis == 1:
                us = us1
            elif axis == 2:
                us = us2
            n_right = count - n_left
            box_lo0 = wp.vec3(INF)
            box_hi0 = wp.vec3(-INF)
            cen_lo0 = wp.vec3(INF)
            cen_hi0 = wp.vec3(-INF)
            box_lo1 = wp.vec3(INF)
            box_hi1 = wp.vec3(-INF)
            cen_lo1 = wp.vec3(INF)
            cen_hi1 = wp.vec3(-INF)
            left_cursor = dst + first
            right_cursor = dst + first + n_left
            for slot in range(src + first, src + first + count):
                s_lo = slot_lo[slot]
                s_hi = slot_hi[slot]
                prim = slot_prim[slot]
                c = centre(s_lo, s_hi)
                left = bool(False)
                if split == 2:
                    left = slot - src - first < n_left
                else:
                    left = bin_of(c[axis], c_lo[axis], us, nb) <= d.plane
                if left:
                    if split == 2:
                        box_lo0 = vmin(box_lo0, s_lo)
                        box_hi0 = vmax(box_hi0, s_hi)
                    cen_lo0 = vmin(cen_lo0, c)
                    cen_hi0 = vmax(cen_hi0, c)
                    slot_lo[left_cursor] = s_lo
                    slot_hi[left_cursor] = s_hi
                    slot_prim[left_cursor] = prim
                    left_cursor += 1
                else:
                    if split == 2:
                        box_lo1 = vmin(box_lo1, s_lo)
                        box_hi1 = vmax(box_hi1, s_hi)
                    cen_lo1 = vmin(cen_lo1, c)
                    cen_hi1 = vmax(cen_hi1, c)
                    slot_lo[right_cursor] = s_lo
                    slot_hi[right_cursor] = s_hi
                    slot_prim[right_cursor] = prim
                    right_cursor += 1
            if split == 1:
                box_lo0 = d.left_lo
                box_hi0 = d.left_hi
                box_lo1 = d.right_lo
                box_hi1 = d.right_hi
            # a one-triangle child is a leaf now; the right child of two or more slots waits on
            # the stack, the left one is next
            for side in range(2):
                c_first = first
                c_count = n_left
                c_out = out
                if side == 1:
                    c_first = first + n_left
                    c_count = n_right
                    c_out = out + n_left
                if c_count == 1:
                    leaf = Node()
                    leaf.aabb_min = slot_lo[dst + c_first]
                    leaf.aabb_max = slot_hi[dst + c_first]
                    leaf.left_first = wp.uint32(c_out)
                    leaf.tri_count = wp.uint32(1)
                    tri_index[c_out] = slot_prim[dst + c_first]
                    rec_nodes[base + n_rec] = leaf
                    rec_key[base + n_rec] = wp.vec2i(2 * rank + side, depth)
                    n_rec += 1
            if n_right > 1:
                st_first[top] = first + n_left
                st_count[top] = n_right
                st_out[top] = out + n_left
                st_depth[top] = depth + 1
                st_key[top] = 2 * rank + 1
                st_lo[top] = box_lo1
                st_hi[top] = box_hi1
                st_clo[top] = cen_lo1
                st_chi[top] = cen_hi1
                top += 1
            if n_left > 1:
                next_first = first
                next_key = 2 * rank
                lo = box_lo0
                hi = box_hi0
                c_lo = cen_lo0
                c_hi = cen_hi0
        rec_nodes[base + n_rec] = rec
        rec_key[base + n_rec] = wp.vec2i(key, depth - 1)
        n_rec += 1
        if next_first >= 0:
            key = next_key
            count = n_left
            depth += 1
        elif top > 0:
            top -= 1
            next_first = st_first[top]
            count = st_count[top]
            out = st_out[top]
            depth = st_depth[top]
            key = st_key[top]
            lo = st_lo[top]
            hi = st_hi[top]
            c_lo = st_clo[top]
            c_hi = st_chi[top]
        first = next_first
    for dd in range(levels):
        if ranks[dd] > 0:
            split_count[dd * subtrees + sub] = ranks[dd]
    rec_total[sub] = n_rec
    rec_levels[sub] = levels


@wp.kernel
def place_subtrees(
    offset: int,
    subtrees: int,
    next_free: int,
    node_first: wp.array(dtype=int),
    node_id: wp.array(dtype=int),
    rec_nodes: wp.array(dtype=Node),
    rec_key: wp.array(dtype=wp.vec2i),
    rec_total: wp.array(dtype=int),
    splits_before: wp.array(dtype=int),  # the exclusive scan of split_count
    nodes: wp.array(dtype=Node),
):
    # each record to the id a level-by-level build gives it: the children of the split node of
    # rank r at depth d are next_free + 2 (splits before (d, subtree) + r) + side
    sub = wp.tid() + offset
    base = 2 * node_first[sub]
    for j in range(base, base + rec_total[sub]):
        rec = rec_nodes[j]
        key = rec_key[j]
        node = node_id[sub]
        if key[0] >= 0:
            node = (
                next_free + 2 * (splits_before[key[1] * subtrees + sub] + key[0] / 2) + key[0] % 2
            )
        if rec.tri_count == wp.uint32(0):
            own = (key[1] + 1) * subtrees + sub
            rec.left_first = wp.uint32(next_free + 2 * (splits_before[own] + int(rec.left_first)))
        nodes[node] = rec
