"""``simulate``: the dynamics of a train under an experiment for many backlash
realizations, as a labelled ``xarray.Dataset``.

It validates the call, chooses the step where asked (``dt="auto"``, through
:mod:`tolstack.dynamics.stepcheck`) and hands the run to
:func:`tolstack.dynamics.kernel_run.run`.
"""

from __future__ import annotations

import json
import warnings

import xarray as xr

from tolstack import validation as check
from tolstack.dynamics.channels import trace_channels
from tolstack.dynamics.experiment import Experiment
from tolstack.dynamics.kernel_run import (
    check_backend,
    check_events,
    checked_gaps,
    gap_position_array,
    run,
)
from tolstack.dynamics.stepcheck import auto_step, failure
from tolstack.dynamics.train import DriveTrain
from tolstack.progress import interactive


def simulate(
    train: DriveTrain,
    experiment: Experiment,
    half_gaps,
    gap_position=None,
    dt: float | str | None = None,
    channels=None,
    progress: bool | None = None,
    allow_large: bool = False,
    backend: str = "cpu",
    locate_events: bool = False,
) -> xr.Dataset:
    """Simulate ``experiment`` on ``train`` for every row of ``half_gaps``.

    Parameters
    ----------
    train : DriveTrain
        Fields may hold one row per realization (shape ``(n, k)``).
    experiment : Experiment
    half_gaps : array_like, shape (n, N)  [m]
        Line-of-action half-gaps ``b`` of stages 1..N (``Chain.half_gaps``), >= 0: the
        dead zone is ``|delta| <= b``, so the backlash along the line of action is ``2 b``.
        With runout (the train's ``eccentricity``) they hold at t = 0, at the train's
        ``runout_phase``, and the gap turns with the gears (docs/model.md §2, "Runout");
        half-gaps that the runout closes somewhere in its cycle are refused.
    gap_position : {"centred", "drive", "back"} or array_like, shape (n, N) or (N,)
        Initial mesh deflection as a fraction of the half-gap, in [-1, 1]: +1 on the
        drive flank, -1 on the back flank. Default ``"centred"``; with the train's
        ``backlash_model="paper"`` the teeth start on the back flank, so that each
        pinion turns through its idle angle ``2 b / r_b`` before first contact
        (docs/model.md §2), and no other position may be given.
    dt : float or "auto", optional  [s]
        RK4 step; default ``train.stable_dt()``. Refused beyond the stability limit.
        It is shortened to divide ``output_dt`` (:func:`step_for`). ``"auto"``: the
        largest step below 0.9 x the limit at which the response measures and metrics
        agree with a run at half the step on a few realizations spanning the gaps
        (:func:`tolstack.dynamics.stepcheck.auto_step`); the check is the result's
        ``step_check`` attribute (JSON).
    channels : sequence of str, optional
        Traces to keep (names of :func:`trace_channels` of the train's N); default
        all; ``()`` keeps none.
    progress : bool, optional
        Show a tqdm bar of the realizations done; None (default): on where stderr is a
        terminal or in a notebook. The realizations then run in groups of
        :data:`GROUP`, one kernel call each: the same numbers, bit for bit.

    allow_large : bool
        Run beyond the memory free now or :data:`tolstack.size.LARGE_STEPS`
        realization-steps (about an hour); a run beyond this machine's memory is refused
        either way (:func:`tolstack.dynamics.kernel_run.guard_run`).
    backend : {"cpu", "cuda"}
        Where the ensemble runs: "cpu" (default), this machine's cores; "cuda", a CUDA
        GPU through numba-cuda (``pip install -e ".[cuda]"``), one realization a thread
        in FP64, the same equations (:mod:`tolstack.dynamics.kernel.cuda`); the numbers
        agree with the CPU's to round-off. Refused, saying why, where numba-cuda or a
        GPU is missing (numba's simulator, ``NUMBA_ENABLE_CUDASIM=1``, stands in for
        one). The step check of ``dt="auto"`` runs on the CPU either way.
    locate_events : bool
        Locate each mesh event (a flank closing or opening, the rectangular stiffness
        switching) inside the RK4 step and finish that realization's step in pieces
        split there (docs/model.md §2, "Events"), so that the traces, impact counts and
        peak forces converge at RK4's order; default False, each RK stage in the force
        law its state is in (first order across a switch). A located step costs about
        2-4x a plain one on a rattling drive (docs/performance.md); on the CPU only.

    An output estimated above :data:`WARN_BYTES` (1 GB) is warned about before the run
    (:func:`output_bytes`); keep fewer ``channels`` or a longer ``output_dt``. Half-gaps
    above 1 mm are refused (they are in metres), unusual ones warned about
    (docs/units.md).

    Returns
    -------
    xarray.Dataset
        Traces on ``(realization, time)``; metrics, ``status`` (0 ok, 1 non-finite,
        2 diverged) and the half-gaps on ``realization`` alone, so that
        ``ds.drop_dims("time").to_dataframe()`` is one row a realization. Attributes:
        the step ``dt`` [s], ``steps``, ``output_every``, ``motor``, the train's
        ``stages`` and its models.
    """
    check.instance("allow_large", allow_large, bool)
    check_backend("backend", backend)
    check_events("locate_events", locate_events, backend)
    gaps = checked_gaps(train, experiment, half_gaps)
    n, stages = gaps.shape
    position = gap_position_array(gap_position, train.backlash_model, n, stages)
    known = trace_channels(stages)
    if isinstance(channels, str):
        raise ValueError(
            f"`channels` = {channels!r}: must be a list of channel names, e.g. [{channels!r}]."
        )
    if channels is not None and not isinstance(channels, list | tuple):
        raise ValueError(f"`channels` = {channels!r}: must be a list of channel names.")
    names = list(known) if channels is None else list(channels)
    for name in names:
        check.one_of("channels", name, tuple(known))

    step_check = None
    if isinstance(dt, str):
        if dt != "auto":
            raise ValueError(f"`dt` = {dt!r}: must be a step in seconds or 'auto'.")
        step_check = auto_step(train, experiment, gaps, gap_position, located=locate_events)
        dt = step_check.dt
        if not step_check.passed:
            warnings.warn(failure(type(experiment).__name__, step_check.as_dict()), stacklevel=2)
    ds = run(
        train,
        experiment,
        gaps,
        position,
        dt,
        names,
        interactive() if progress is None else bool(progress),
        allow_large,
        backend,
        locate_events,
    )
    if step_check is not None:
        ds.attrs["step_check"] = json.dumps(step_check.as_dict())
    return ds
