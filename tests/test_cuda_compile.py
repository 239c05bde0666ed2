"""Every kernel module compiles for a GPU, on a machine without one.

CI has no GPU, so nothing here can run a kernel on ``cuda``. But Warp's wheel carries NVRTC,
which compiles a module to PTX without a driver (``wp.compile_aot_module``): CUDA-only code
generation errors (a builtin with no GPU overload, a type the device code rejects, a Python
construct the CPU path happens to accept) then fail here instead of on a user's first GPU run.
It checks the code generation, not the results: ``WARP_MAS_TEST_DEVICE=cuda:0`` runs the suite
on a real GPU.
"""

import importlib
import pkgutil
from pathlib import Path

import pytest
import warp as wp

import warp_mas

#: The architectures compiled for: the oldest that Warp 1.19's NVRTC supports (sm_75, Turing)
#: and sm_90 (the H100 of the project's GPU checks).
ARCHS = (75, 90)


def kernel_modules() -> list[str]:
    """Every module of the package whose source defines a Warp kernel."""
    root = Path(warp_mas.__file__).parent
    names = []
    for info in pkgutil.walk_packages([str(root)], prefix="warp_mas."):
        path = root.joinpath(*info.name.split(".")[1:])
        source = path.with_suffix(".py") if not info.ispkg else path / "__init__.py"
        text = source.read_text() if source.exists() else ""
        if "@wp.kernel" in text or "wp.kernel(" in text:
            names.append(info.name)
    return sorted(names)


def test_the_kernel_modules_are_found():
    modules = kernel_modules()
    for expected in ("warp_mas.kernels.bresenham", "warp_mas.kernels.exact", "warp_mas.kernels.shading",
                     "warp_mas.kernels.adjoints", "warp_mas.render.view"):
        assert expected in modules


@pytest.mark.parametrize("module", kernel_modules())
def test_kernel_module_compiles_for_cuda(module, tmp_path):
    wp.init()
    supported = set(wp.get_cuda_supported_archs())
    archs = [a for a in ARCHS if a in supported]
    if not archs:
        pytest.skip(f"this Warp build compiles for no CUDA architecture of {ARCHS} (supported: {sorted(supported)})")
    importlib.import_module(module)
    paths = wp.compile_aot_module(module, arch=archs, module_dir=tmp_path, use_ptx=True)
    assert len(paths) == len(archs)
    for path in paths:
        text = Path(path).read_text()
        assert ".entry" in text  # PTX with at least one kernel in it
