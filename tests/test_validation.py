"""Every bad-input rule raises a ValueError naming the field, the value and the rule."""

import math

import pytest

import tolstack as ts

D = ts.Deviation


def stage(**change):
    kw = dict(
        module=1.0,
        teeth=(18, 90),
        pressure_angle=20.0,
        thickness=(D(45, 20), D(60, 25)),
        centre_distance=D.symmetric(15),
    )
    return ts.Stage(**(kw | change))


@pytest.mark.parametrize(
    "make, pattern",
    [
        (lambda: D(upper=10, lower=20), r"`upper` = 10: must be >= `lower` = 20"),
        (lambda: D(upper=math.nan, lower=0), r"`upper` = nan: must be finite"),
        (
            lambda: D(10, 0, distribution="lognormal"),
            r"`distribution` = 'lognormal': must be one of",
        ),
        (lambda: D(10, 0, mean_shift=6), r"`mean_shift` = 6: must lie within the half-band ±5"),
        (lambda: D(10, 0, "uniform", mean_shift=1), r"`mean_shift` = 1: must be 0 for a uniform"),
        (lambda: D(10, 0, sigma_level=0), r"`sigma_level` = 0: must be > 0"),
        (lambda: stage(module=0.0), r"`module` = 0.0: must be > 0"),
        (lambda: stage(module=-1), r"`module` = -1: must be > 0"),
        (lambda: stage(module=math.nan), r"`module` = nan: must be finite"),
        (lambda: stage(teeth=(0, 90)), r"`teeth\[0\]` = 0: must be >= 1"),
        (lambda: stage(teeth=(18, 90.5)), r"`teeth\[1\]` = 90.5: must be a whole number"),
        (lambda: stage(pressure_angle=45.0), r"`pressure_angle` = 45.0: must lie in \(0, 45\)"),
        (lambda: stage(pressure_angle=0), r"`pressure_angle` = 0: must lie in \(0, 45\)"),
        (lambda: ts.Chain([stage()]).sample(n=1, seed=0), r"`n` = 1: must be >= 2"),
        (
            lambda: ts.Chain([stage()]).sample(n=10, seed=0, method="halton"),
            r"`method` = 'halton': must be one of",
        ),
        (lambda: ts.Chain([]), r"`stages` = \(\): must be a non-empty"),
        (lambda: ts.return_difference(stage(), constant=-1), r"`constant` = -1: must be > 0"),
    ],
)
def test_bad_input_names_field_value_and_rule(make, pattern):
    with pytest.raises(ValueError, match=pattern):
        make()
