"""``python -m fourbar.sweep SPEC.toml --output FILE.csv|.parquet [--scheduler tcp://HOST:8786]``:
the sweep spec ``fourbar sweep`` reads, run locally on all cores or on a Dask cluster (see
:func:`fourbar.sweep`, docs/sweeps.md).

Importing this module (``import fourbar.sweep``) rebinds the package's ``sweep`` attribute to
it, so the module is callable: ``fourbar.sweep(...)`` stays the function either way.
"""

import sys
import types
from typing import Any

from ._sweep import main
from ._sweep import sweep as _sweep


class _CallableModule(types.ModuleType):
    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        return _sweep(*args, **kwargs)


if __name__ == "__main__":
    sys.exit(main())
else:
    sys.modules[__name__].__class__ = _CallableModule
