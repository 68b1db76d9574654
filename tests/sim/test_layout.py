"""Seeded layouts of the legged pick-and-place variants (pure numpy, no simulator)."""

from __future__ import annotations

import dataclasses

import numpy as np

from lerobot_decowam.sim.legged.layout import VARIANTS, sample_layout

SEEDS = range(200)


def layouts(variant):
    return [sample_layout(np.random.default_rng(seed), variant) for seed in SEEDS]


def test_near_variant_draws_from_its_narrow_ranges():
    near = VARIANTS["near"]
    drawn = layouts(near)
    cubes = np.array([layout.cube for layout in drawn])
    starts = np.array([layout.base for layout in drawn])
    assert np.all((cubes[:, 0] >= near.cube_x[0]) & (cubes[:, 0] <= near.cube_x[1]))
    assert np.all((cubes[:, 1] >= near.cube_y[0]) & (cubes[:, 1] <= near.cube_y[1]))  # never mirrored
    assert np.all(np.abs(cubes[:, 2]) <= near.cube_yaw)
    assert all(layout.target[1] > layout.cube[1] for layout in drawn)  # always carried towards +y
    # Start poses spread over centimetres here, over decimetres in the short variant.
    short_starts = np.array([layout.base for layout in layouts(VARIANTS["short"])])
    assert np.ptp(starts[:, 1]) < 0.1 < np.ptp(short_starts[:, 1])
    assert np.ptp(starts[:, 2]) < 0.07 < np.ptp(short_starts[:, 2])


def test_fixing_a_range_leaves_the_other_draws_of_a_seed_unchanged():
    """Every variant draws in one order, so a seed's layout changes only where a range differs."""
    short = VARIANTS["short"]
    unmirrored = dataclasses.replace(short, mirror=False)
    for a, b in zip(layouts(short), layouts(unmirrored), strict=True):
        assert a.cube[0] == b.cube[0] and a.cube[2] == b.cube[2] and a.dock == b.dock
        assert abs(a.cube[1]) == abs(b.cube[1])
        assert a.base[0] == b.base[0] and a.base[2] == b.base[2]
    # About half the short layouts are mirrored, none of the unmirrored ones.
    mirrored = sum(layout.target[1] < layout.cube[1] for layout in layouts(short))
    assert 70 < mirrored < 130
    assert not any(layout.target[1] < layout.cube[1] for layout in layouts(unmirrored))
