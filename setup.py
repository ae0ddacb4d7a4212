"""Build of the compiled kernels (src/trajrisk/_ck): ``pip install -e .``."""

from Cython.Build import cythonize
from setuptools import Extension, setup

extensions = [
    Extension(f"trajrisk._ck.{name}", [f"src/trajrisk/_ck/{name}.pyx"], extra_compile_args=["-O3"])
    for name in ("_bvn2d", "_pair2d", "_events2d")
]

setup(
    ext_modules=cythonize(
        extensions,
        compiler_directives={
            "language_level": 3,
            "boundscheck": False,
            "wraparound": False,
            "cdivision": True,
            "initializedcheck": False,
        },
    ),
    package_data={"trajrisk._ck": ["*.pxd", "*.pyx"]},  # the .pxd for modules that cimport the kernel
    exclude_package_data={"trajrisk._ck": ["*.c"]},  # generated
)
