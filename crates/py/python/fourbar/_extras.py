"""The optional dependencies of the plotting entry points, and the one-line error that names
the extra to install when one is missing."""

from __future__ import annotations

import importlib
from types import ModuleType

#: Extra → what ``pip install`` needs (the package's optional-dependencies in pyproject.toml).
_EXTRAS = {
    "plot": "matplotlib",
    "animate": "matplotlib, mcap and foxglove-schemas-protobuf",
    "dask": "dask[distributed]",
    "parquet": "pyarrow",
}


class MissingExtra(ImportError):
    """An optional dependency of a plotting entry point is not installed."""


def require(module: str, what: str, extra: str) -> ModuleType:
    """Imports ``module`` for ``what``, or raises :class:`MissingExtra` with one line naming the
    extra to install."""
    try:
        return importlib.import_module(module)
    except ImportError:
        raise MissingExtra(
            f"{what} needs {_EXTRAS[extra]}, which is not installed: "
            f"pip install './crates/py[{extra}]' (or pip install 'fourbar[{extra}]')"
        ) from None
