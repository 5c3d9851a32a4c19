"""warp kernels over bvhlab's flat arrays, installed as ``bvhlab.kernels``.

Importing them changes none of warp's settings: the backend glue
(:mod:`bvhlab.backends.warp_trace`) quiets warp's start-up output when it first launches.
"""
