"""Closest and any hits on a warp device for the interop, with small queries kept cheap.

A batch of rays goes through :class:`bvhlab.backends.warp_trace.Launch` as any bvhlab trace
does. What a one-ray query costs there is set-up, not traversal: wrapping every buffer in a warp
array, slicing it per chunk, packing the kernel's arguments into a C struct and the checks of a
launch. :class:`WarpQuery` pays that once per tree: it keeps a
:class:`~bvhlab.backends.warp_trace.Launch` over a buffer of :data:`SMALL_BATCH` rays whose numpy
arrays the warp arrays alias (on the CPU), records its kernel launch (``wp.launch(...,
record_cmd=True)``) and packs the recorded arguments once. A query of up to :data:`SMALL_BATCH`
rays writes the rays into the buffer and calls the compiled kernel with the packed arguments (the
call a recorded CPU launch makes, without packing them again); the launch size is set only when it
changes. Larger queries take the ordinary chunked, multi-threaded path.
"""

from __future__ import annotations

import ctypes

import numpy as np

from bvhlab.backends import warp_trace
from bvhlab.core.bvh import BVH
from bvhlab.core.rays import MISS, Rays

#: Rays a query may have to take the recorded small-query launch.
SMALL_BATCH = 64


class _Recorder:
    """Stands in for the ``warp`` module inside one Launch: its ``launch`` records the command
    instead of running it, so the interop gets the Launch's own argument list, whatever it is."""

    def __init__(self, wp):
        self._wp = wp
        self.command = None

    def __getattr__(self, name):
        return getattr(self._wp, name)

    def launch(self, *args, **kwargs):
        self.command = self._wp.launch(*args, record_cmd=True, **kwargs)
        return self.command


class _Replay:
    """One recorded CPU launch over the small-query buffer, replayed for ``n`` rays.

    The kernel's arguments are packed into warp's C argument struct once (warp's own packing,
    :func:`warp._src.context._build_cpu_args_structs`); a replay calls the compiled forward
    function with it, as ``Launch.launch`` does on the CPU. Where warp's inside is not what this
    expects (another warp version, a cooperative CPU launch), it replays through
    ``Launch.launch``, which packs the arguments on every call.
    """

    def __init__(self, command, buffer: Rays, record: np.ndarray, overflow: np.ndarray):
        self.command = command
        self.buffer = buffer
        self.record = record
        self.overflow = overflow
        self.n = None
        self._forward = None
        try:
            from warp._src.context import _build_cpu_args_structs

            if command.block_dim <= 1 and not command.adjoint and command.device.is_cpu:
                args, _ = _build_cpu_args_structs(
                    command.kernel, command.hooks, command.params, False
                )
                self._args = args  # the byref below does not keep it alive on its own
                self._args_ref = ctypes.byref(args)
                self._forward = command.hooks.forward
        except (ImportError, AttributeError, TypeError):
            self._forward = None

    def __call__(self, n: int) -> None:
        if self.n != n:  # set_dim validates: worth skipping when unchanged
            self.command.set_dim(n)
            self.n = n
            self._bounds_ref = ctypes.byref(self.command.bounds)
        if self._forward is not None:
            self._forward(self._bounds_ref, self._args_ref)
        else:
            self.command.launch()
        if self.overflow[0]:
            raise RuntimeError("traversal stack overflow: the tree is deeper than the kernel's")


class WarpQuery:
    """Closest-hit and any-hit launches of one tree on a warp backend.

    Parameters
    ----------
    bvh : BVH
    backend : {"warp-cpu", "warp-cuda"}
    """

    def __init__(self, bvh: BVH, backend: str):
        self.bvh = bvh
        self.backend = backend
        self._small = {}  # any_hit -> its replay (None: not possible), made on first use
        self._cpu = warp_trace.device_name(backend) == "cpu"

    def _recorded(self, any_hit: bool) -> _Replay | None:
        """The replay of a launch for up to SMALL_BATCH rays, or None where the Launch's inside
        is not what this expects (then every query takes the ordinary path)."""
        buffer = Rays(np.zeros((SMALL_BATCH, 3)), np.tile([0.0, 0.0, 1.0], (SMALL_BATCH, 1)))
        launch = warp_trace.Launch(self.bvh, buffer, backend=self.backend, any_hit=any_hit)
        try:
            recorder = _Recorder(launch._wp)
            launch._wp = recorder
            launch._launch(0, SMALL_BATCH)
            launch._wp = recorder._wp
            command = recorder.command
            overflow = launch.buffers.overflow.numpy()  # aliases the device word on the CPU
            record = launch.buffers.record
        except (AttributeError, TypeError):
            return None
        if command is None or not hasattr(command, "set_dim"):
            return None
        replay = _Replay(command, buffer, record, overflow)
        replay.launch = launch  # keeps the device arrays the command points at alive
        return replay

    def closest(
        self, origins: np.ndarray, directions: np.ndarray, any_hit: bool = False, want_t=True
    ):
        """``(t, prim)`` of the nearest (or any) hit: (n,) float32 (inf on a miss; ``None``
        without ``want_t``) and (n,) int64 (-1 on a miss). ``origins``, ``directions`` (n, 3);
        directions nonzero."""
        n = len(origins)
        small = None
        if self._cpu and 0 < n <= SMALL_BATCH:
            if any_hit not in self._small:
                self._small[any_hit] = self._recorded(any_hit)
            small = self._small[any_hit]
        if small is not None:
            small.buffer.origins[:n] = origins
            small.buffer.directions[:n] = directions
            small(n)
            record = small.record[:n]
            t, prim = record["t"], record["inst_prim"]
        else:
            hits = warp_trace.intersect(
                self.bvh, Rays(origins, directions), backend=self.backend, any_hit=any_hit
            )
            t, prim = hits.t, hits.record["inst_prim"]
        miss = prim == MISS
        prim = prim.astype(np.int64)
        prim[miss] = -1
        return (np.where(miss, np.inf, t) if want_t else None), prim
