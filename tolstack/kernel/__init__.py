"""The jitted kernel layer: numba, numpy and math only.

Nothing here knows about units, pandas, xarray or studies. The API in
:mod:`tolstack.simulate` builds the flat arrays described in :mod:`.layout`, calls
:func:`.ensemble.integrate` and labels what comes back.
"""

import os

# The kernel's loops over lanes have a trip count fixed at compile time; LLVM unrolls
# them fully, and only its SLP vectoriser (off in numba by default) then packs the
# unrolled lanes into SIMD instructions: 30 instead of 26 M realization-steps/s on the
# benchmark. It takes effect if numba is not imported before tolstack; results are the
# same either way (no fast-math: the same IEEE operations, packed or not).
os.environ.setdefault("NUMBA_SLP_VECTORIZE", "1")
