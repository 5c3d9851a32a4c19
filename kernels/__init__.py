"""warp kernels over bvhlab's flat arrays, installed as ``bvhlab.kernels``."""
