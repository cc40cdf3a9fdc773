"""The search space and the admissible region of tdectl tune."""

import math

import numpy as np
import pytest

from tdectl_ros.core import ConfigError
from tdectl_ros.core.build import build_model
from tdectl_ros.core.stability import spectral_radius
from tdectl_ros.tuning.space import (Dimension, reference_workspace, Region, round_gain,
                                     search_space, SearchSpace, uses_mbar)


def region_of(cfg, rho_max=0.9):
    grid, lo, hi = reference_workspace(cfg)
    return Region(rho_max, grid, lo, hi, uses_mbar(cfg.law))


def test_workspace_is_the_box_of_the_reference_and_q0(recommended):
    _, lo, hi = reference_workspace(recommended)
    # y_i = a_i (sin + cos) = a_i sqrt(2) sin(pi t + pi/4): range +-0.4 sqrt(2), +-0.6 sqrt(2);
    # q0 = 0.55 lies inside both
    assert lo == pytest.approx([-0.4 * math.sqrt(2), -0.6 * math.sqrt(2)], abs=1e-5)
    assert hi == pytest.approx([0.4 * math.sqrt(2), 0.6 * math.sqrt(2)], abs=1e-5)
    moved = recommended.with_params({'simulation.q0': [0.55, 1.2]})
    assert reference_workspace(moved)[2][1] == pytest.approx(1.2)


def test_ranges_of_the_proposed_law(recommended):
    space = search_space(recommended)
    assert [d.label for d in space.dims] == ['mbar[0]', 'mbar[1]', 'k1[0]', 'k1[1]', 'k2[0]',
                                             'k2[1]', 'j[0]', 'j[1]']
    by = {d.label: d for d in space.dims}
    # rate gains up to max_rate / L = 0.5 / 1 ms = 500 1/s; J from 1 (> 0.5, Eq. 13)
    assert (by['k1[0]'].lower, by['k1[0]'].upper) == (0.1, 500.0)
    assert (by['j[1]'].lower, by['j[1]'].upper) == (1.0, 500.0)
    # Mbar: [0.05 min M_ii, 2 max M_ii] over the workspace, |q2| <= 0.6 sqrt(2):
    #   M22 = m2 r2^2 = 0.85 * 0.31^2 = 0.081685 (constant)
    #   M11 = (m1 + m2) r1^2 + m2 r2^2 + 2 m2 r1 r2 cos q2, largest at q2 = 0, smallest at the edge
    m22 = 0.85 * 0.31 ** 2
    m11 = [2.85 * 0.38 ** 2 + m22 + 2 * 0.85 * 0.38 * 0.31 * math.cos(q2)
           for q2 in (0.6 * math.sqrt(2), 0.0)]
    assert (by['mbar[1]'].lower, by['mbar[1]'].upper) == pytest.approx((0.05 * m22, 2 * m22))
    assert (by['mbar[0]'].lower, by['mbar[0]'].upper) == pytest.approx(
        (0.05 * m11[0], 2 * m11[1]), rel=1e-4)


def test_proof_conditions_hold_on_the_whole_box(recommended):
    space = search_space(recommended, gains=('p1', 'j', 'mu', 'k1'))
    by = {d.gain: d for d in space.dims}
    assert by['p1'].lower > 0.5 and by['j'].lower > 0.5             # Eqs. (41), (13)
    assert 0.0 < by['mu'].lower < by['mu'].upper < 1.0 and not by['mu'].log   # Eq. (29)
    # ... and the table itself refuses the edge: J = 0.5 does not build a Config
    with pytest.raises(ConfigError, match=r'gains.j: expected values > 0.5'):
        recommended.with_params({'gains.j': [0.5, 50.0]})


def test_gains_of_the_other_laws(recommended):
    assert search_space(recommended, law='tdc').gains == ('mbar', 'kp', 'kd')
    assert search_space(recommended, law='pd').gains == ('kp', 'kd')
    assert search_space(recommended, law='tde_backstepping').gains == ('mbar', 'k1', 'k2')
    tdc = {d.label: d for d in search_space(recommended, law='tdc').dims}
    assert tdc['kp[0]'].upper == pytest.approx(500.0 ** 2)            # kp L^2 <= 0.25
    with pytest.raises(ConfigError, match='law pd has no Mbar'):
        search_space(recommended, law='pd', gains=('mbar', 'kp'))
    with pytest.raises(ConfigError, match='expected names among'):
        search_space(recommended, gains=('k3',))


def test_encode_decode_round_trip(recommended):
    space = search_space(recommended)
    over = space.overrides(space.encode(recommended), recommended)
    assert over['gains.mbar'] == pytest.approx(list(recommended.gains.mbar), rel=1e-5)
    assert over['gains.j'] == pytest.approx([50.0, 50.0], rel=1e-5)
    d = Dimension('k1', 0, 0.1, 500.0)
    value = d.from_unit(0.3137)
    assert value == round_gain(value) and len(repr(value).replace('.', '')) <= 8


def test_lemma1_violation_is_refused_with_its_radius(recommended):
    space = search_space(recommended)
    region = region_of(recommended)
    inside = space.candidate(space.encode(recommended), recommended, region)
    assert inside.admissible and inside.config is not None
    assert inside.lemma1 == pytest.approx(
        spectral_radius(build_model(recommended), recommended.gains.mbar, region.workspace).max())
    assert inside.lemma1 < 0.9
    # twice the largest M22 along the workspace: rho >= |1 - 2| = 1 at least
    heavy = recommended.with_params({'gains.mbar': [0.25, 0.2]})
    out = space.candidate(space.encode(heavy), recommended, region)
    assert not out.admissible and out.config is None
    assert out.reason.startswith('Lemma 1: max spectral radius') and out.lemma1 > 1.0
    # a laxer margin admits the recommended Mbar but not a tighter one
    assert not space.candidate(space.encode(recommended), recommended,
                               region_of(recommended, rho_max=0.5)).admissible


def test_table_rule_violation_is_refused_before_lemma1(recommended):
    # A range beyond 1 / L: the parameter table's rule gains_act_within_a_period refuses it.
    space = SearchSpace('proposed', (Dimension('k1', 0, 0.1, 5000.0),))
    out = space.candidate([1.0], recommended, region_of(recommended))
    assert not out.admissible and math.isnan(out.lemma1)
    assert out.reason.startswith('parameter table: gains.k1[0]: expected a value below 1/L')


def test_lemma1_does_not_apply_without_mbar(recommended):
    pd = recommended.with_params({'law': 'pd'})
    region = region_of(pd)
    assert not region.applies
    reason, rho = region.check(pd.with_params({'gains.mbar': [5.0, 5.0]}))
    assert reason is None and math.isnan(rho)


def test_unit_mapping_is_clipped_and_logarithmic():
    d = Dimension('k2', 0, 1.0, 100.0)
    assert d.from_unit(0.5) == pytest.approx(10.0)
    assert d.from_unit(-3.0) == 1.0 and d.from_unit(7.0) == 100.0
    assert d.to_unit(1000.0) == 1.0
    lin = Dimension('mu', None, 0.05, 0.95, log=False)
    assert lin.from_unit(0.5) == pytest.approx(0.5)
    assert np.isclose(lin.to_unit(0.5), 0.5)
