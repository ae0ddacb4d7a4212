"""Build of the compiled kernels (src/trajrisk/_ck: 2D pairs and the pair driver;
src/trajrisk/_ck3: 3D masses and pairs): ``pip install .`` compiles them."""

from Cython.Build import cythonize
from setuptools import Extension, setup

_DIRECTIVES = {"language_level": 3, "boundscheck": False, "wraparound": False, "cdivision": True, "initializedcheck": False}
# -ffp-contract=off: no fused multiply-adds where a platform has them, so that
# the kernels round as the numpy references do (a polygon's sign tests)
_MODULES = ["_ck._bvn2d", "_ck._polygon2d", "_ck._work2d", "_ck._plackett2d", "_ck._mehler2d", "_ck._kibble2d",
            "_ck._screen2d", "_ck._pair2d", "_ck._events2d", "_ck3._special", "_ck3._mass3", "_ck3._mehler3",
            "_ck3._plackett3"]

setup(
    ext_modules=cythonize(
        [Extension(f"trajrisk.{m}", [f"src/trajrisk/{m.replace('.', '/')}.pyx"], extra_compile_args=["-O3", "-ffp-contract=off"]) for m in _MODULES],
        compiler_directives=_DIRECTIVES,
        include_path=["src"],
    ),
    package_data={"trajrisk._ck": ["*.pxd", "*.pyx"], "trajrisk._ck3": ["*.pxd", "*.pyx"]},
    exclude_package_data={"trajrisk._ck": ["*.c"], "trajrisk._ck3": ["*.c"]},  # generated
)
