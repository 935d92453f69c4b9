"""The jitted kernel layer: numba, numpy and math only.

Nothing here knows about units, pandas, xarray or studies. The API in
:mod:`tolstack.simulate` builds the flat arrays described in :mod:`.layout`, calls
:func:`.ensemble.integrate` and labels what comes back.
"""
