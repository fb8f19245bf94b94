"""``python -m fourbar.sweep SPEC.toml --output FILE.csv|.parquet [--scheduler tcp://HOST:8786]``:
the sweep spec ``fourbar sweep`` reads, run locally on all cores or on a Dask cluster (see
:func:`fourbar.sweep`, docs/sweeps.md)."""

import sys

from ._sweep import main

if __name__ == "__main__":
    sys.exit(main())
