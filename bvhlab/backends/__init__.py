"""Backends behind :func:`bvhlab.trace.trace`: the glue that runs the warp kernels of
:mod:`bvhlab.kernels` on the CPU or CUDA (the numpy reference is the stage module
:mod:`bvhlab.traverse`)."""
