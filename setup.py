"""Builds the compiled loops (``ins.kernels``): C extensions made by Cython from the
modules' own Python source, optional: without a C compiler the source runs as is."""

import ast
from pathlib import Path

from setuptools import Extension, setup


def kernels() -> list[str]:
    """``ins.kernels.MODULES``, read from its source (the package is not importable while
    it is being built): the one list of the compiled modules."""
    tree = ast.parse((Path(__file__).parent / "ins" / "kernels.py").read_text())
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(
            getattr(t, "id", "") == "MODULES" for t in node.targets
        ):
            return list(ast.literal_eval(node.value))
    raise RuntimeError("ins/kernels.py defines no MODULES")


def extensions():
    try:
        from Cython.Build import cythonize
    except ImportError:  # building without Cython: the pure-Python modules only
        return []
    # -ffp-contract=off: no fused multiply-add, so the compiled loops give the same
    # IEEE results as the source run by Python; -g0: no debug information (Python's
    # CFLAGS ask for it), 8.7 of the loops' 10.8 MB, the same machine code
    exts = [
        Extension(
            m,
            [m.replace(".", "/") + ".py"],
            optional=True,
            extra_compile_args=["-O3", "-ffp-contract=off", "-g0"],
        )
        for m in kernels()
    ]
    # indices are in range by construction: no bounds, negative-index or initialisation
    # checks in the loops; division keeps Python's semantics (ZeroDivisionError)
    directives = {
        "boundscheck": False,
        "wraparound": False,
        "initializedcheck": False,
        "infer_types": True,
        "cdivision": False,
    }
    return cythonize(exts, language_level=3, quiet=True, compiler_directives=directives)


setup(ext_modules=extensions())
