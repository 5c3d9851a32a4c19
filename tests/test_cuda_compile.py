"""Every kernel module compiles for a GPU, also on a machine without one.

warp compiles CUDA code with NVRTC, which needs no driver: this catches a kernel, or a native
snippet's CUDA branch, that only the host compiler has seen. It says nothing about what the
code computes on a GPU (the ``cuda`` test cases do, where a GPU is present).
"""

import importlib
import pkgutil

import pytest

wp = pytest.importorskip("warp")

#: An H100's architecture (the GPUs bvhlab's figures come from).
ARCH = 90

import bvhlab.kernels  # noqa: E402

#: Every module of bvhlab.kernels (a new one is covered without a change here).
MODULES = sorted(info.name for info in pkgutil.iter_modules(bvhlab.kernels.__path__))


def _nvrtc_targets():
    wp.init()
    try:
        return set(wp.get_cuda_supported_archs())
    except Exception:  # a warp without CUDA support
        return set()


@pytest.mark.parametrize("name", MODULES)
def test_the_kernel_module_compiles_for_cuda(name, tmp_path):
    assert len(MODULES) >= 9  # the package's kernel modules were found
    if ARCH not in _nvrtc_targets():
        pytest.skip(f"this warp cannot compile for sm_{ARCH} (no CUDA support or no NVRTC)")
    module = importlib.import_module(f"bvhlab.kernels.{name}")
    binaries = wp.compile_aot_module(module, arch=ARCH, module_dir=tmp_path)
    assert binaries and all(path.stat().st_size > 0 for path in binaries)


@pytest.mark.parametrize("watertight", [True, False], ids=["watertight", "moller"])
@pytest.mark.parametrize("layout", ["twobox", "wide4"])
def test_the_bounded_kernels_compile_for_cuda(layout, watertight, tmp_path):
    # made on demand in modules of their own, so the loop over bvhlab.kernels does not see them
    if ARCH not in _nvrtc_targets():
        pytest.skip(f"this warp cannot compile for sm_{ARCH} (no CUDA support or no NVRTC)")
    kernels = importlib.import_module(f"bvhlab.kernels.{layout}")
    kernel = kernels.closest_hit_kernel(watertight, "bounded")
    assert kernel.module.name != f"bvhlab.kernels.{layout}"
    binaries = wp.compile_aot_module(kernel.module, arch=ARCH, module_dir=tmp_path)
    assert binaries and all(path.stat().st_size > 0 for path in binaries)
