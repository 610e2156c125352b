"""gdmesh: conforming curved meshes of particle composites from the exact
generalized Delaunay partition (Peterseim 2010)."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("gdmesh")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0"

from gdmesh._kernel_cache import prepare_kernel_cache  # noqa: E402

prepare_kernel_cache()  # (before any module imports numba: it reads NUMBA_CACHE_DIR then)
