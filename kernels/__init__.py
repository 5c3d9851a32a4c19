"""warp kernels over bvhlab's flat arrays, installed as ``bvhlab.kernels``."""

import warp as _wp

# keep warp's start-up banner and per-module load lines out of the output (warp >= 1.10 reads
# log_level; older releases read quiet)
_wp.config.quiet = True
if hasattr(_wp, "LOG_WARNING"):
    _wp.config.log_level = _wp.LOG_WARNING
