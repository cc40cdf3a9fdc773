"""The --vary / --perturb spec: parsing, seeded draws, and the overrides they give."""

import numpy as np
import pytest

from tdectl_ros.core import ConfigError
from tdectl_ros.tuning.variations import (apply_factors, DEFAULT_SCALES, draw_variations,
                                          parse_vary)


def test_defaults_groups_and_later_items_override():
    spec = parse_vary('plant,disturbance')
    assert [(v.name, v.scale) for v in spec.items] == [
        ('masses', 0.2), ('lengths', 0.2), ('disturbance', 0.5)]
    spec = parse_vary('all,limits=0,masses=0.1')
    assert spec.get('masses').scale == 0.1
    assert spec.get('limits').scale == 0.0
    assert spec.get('frequency').scale == DEFAULT_SCALES['frequency']
    assert parse_vary('none').items == ()
    assert parse_vary('limits=0.2:5').get('limits').factors_of_levels() == pytest.approx(
        (0.8, 0.9, 1.0, 1.1, 1.2))


@pytest.mark.parametrize('spec, match', [
    ('mass', 'expected names among'),
    ('masses=1.0', r'expected a scale in \[0, 1\)'),
    ('masses=-0.1', r'expected a scale in \[0, 1\)'),
    ('masses=abc', 'expected a number'),
    ('masses=0.1:3', 'levels .* apply to limits only'),
    ('limits=0.1:0', 'at least 1 level'),
])
def test_bad_specs_are_refused_with_the_reason(spec, match):
    with pytest.raises(ConfigError, match=match):
        parse_vary(spec)


def test_draws_are_seeded_and_within_the_ranges(recommended):
    spec = parse_vary('all')
    a = draw_variations(recommended, spec, 50, 7)
    b = draw_variations(recommended, spec, 50, 7)
    assert [d.overrides for d in a] == [d.overrides for d in b]
    assert [d.overrides for d in a] != [d.overrides for d in draw_variations(
        recommended, spec, 50, 8)]
    masses = np.array([d.factors['masses'] for d in a])
    assert masses.shape == (50, 2) and np.all((masses >= 0.8) & (masses <= 1.2))
    assert np.all(np.abs(masses - 1.0) > 0.0)
    limits = {d.factors['limits'][0] for d in a}
    assert limits <= {0.9, 1.0, 1.1} and len(limits) == 3
    d = a[0]
    # plant.masses = nominal (2.0, 0.85) times the factors; both limits by one factor
    assert d.overrides['plant.masses'] == pytest.approx(
        [2.0 * d.factors['masses'][0], 0.85 * d.factors['masses'][1]])
    f = d.factors['limits'][0]
    assert d.overrides['limits.effort_min'] == pytest.approx([-16.0 * f, -16.0 * f])
    assert d.overrides['limits.effort_max'] == pytest.approx([15.0 * f, 15.0 * f])
    assert d.overrides['reference.omega'] == pytest.approx([np.pi * d.factors['frequency'][0]] * 2)
    recommended.with_params(d.overrides)       # a valid configuration


def test_specs_share_the_numbers_of_what_both_vary(recommended):
    # Every draw takes the same uniforms whatever the spec: common random numbers.
    only = draw_variations(recommended, parse_vary('masses'), 5, 3)
    both = draw_variations(recommended, parse_vary('masses,frequency'), 5, 3)
    for x, y in zip(only, both):
        assert x.overrides['plant.masses'] == y.overrides['plant.masses']
        assert 'reference.omega' not in x.overrides and 'reference.omega' in y.overrides


def test_factors_apply_to_another_nominal_plant(recommended):
    d = draw_variations(recommended, parse_vary('masses'), 1, 0)[0]
    heavy = recommended.with_params({'plant.masses': [4.0, 1.7]})
    over = apply_factors(heavy, parse_vary('masses'), d.factors)
    assert over['plant.masses'] == pytest.approx([2.0 * m for m in d.overrides['plant.masses']])


def test_plant_variations_need_the_two_link_model():
    from tdectl_ros.core import load_config
    from tdectl_ros.resources import config_path
    omni = load_config(config_path('omni_experiment'))
    with pytest.raises(ConfigError, match='masses varies plant.masses of the two_link model'):
        draw_variations(omni, parse_vary('masses'), 1, 0)
    assert draw_variations(omni, parse_vary('disturbance'), 1, 0)[0].overrides
