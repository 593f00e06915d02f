"""``python -m tpms_grower``: the command line (cli.py)."""

import os

# One BLAS thread unless the caller asks for more: on small machines the second thread only spins
# (the same wall time, a core taken from whatever else runs).  Set before numpy loads.
for name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(name, "1")

from .cli import main  # noqa: E402

raise SystemExit(main())
