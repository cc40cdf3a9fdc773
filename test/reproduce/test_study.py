"""
The study: which runs exist, how they are batched, and the quick regression.

The regression tests read the main batches of ``tdectl reproduce --quick``
(L = 1 ms, T = 2 s) and pin the ordering and the rough size of the metrics.
Expected values were produced by ``tdectl reproduce --quick --output
/tmp/repro_quick`` (its ``table2.csv``).
"""

from dataclasses import replace
from itertools import combinations

import numpy as np
import pytest

from tdectl_ros.core import build_controller, build_model, ConfigError, law_names
from tdectl_ros.core.laws import get_law
from tdectl_ros.reproduce import (Case, GroupId, Law, member_config, MemberId, MissingRunError,
                                  Reading, RunKey, Settings, ShippedConfigs,
                                  study_groups, TABLE2_METHODS, Variant)


def _m(study, law, case):
    return study.get(Reading.MAIN, law, Case(case)).final


# Expected (RMSE j1, RMSE j2) [rad] of the quick run, per (law, case).
QUICK_RMSE = {
    (Law.TDE, 1): (0.0822, 0.0496),
    (Law.AUX, 1): (0.0801, 0.0496),
    (Law.MODEL, 1): (0.3348, 1.3077),
    (Law.PROPOSED, 1): (0.4833, 0.3509),
    (Law.TDE, 2): (0.0914, 0.0778),
    (Law.AUX, 2): (0.0768, 0.0778),
    (Law.MODEL, 2): (0.4882, 2.4669),
    (Law.PROPOSED, 2): (0.6410, 0.5616),
}


@pytest.mark.parametrize('law,case', sorted(QUICK_RMSE, key=lambda k: (k[0].value, k[1])))
def test_quick_rmse_pinned(quick_study, law, case):
    # The simulation is deterministic (no random state, fixed-step RK4), so on
    # the same numpy the numbers repeat to ~1e-12.  The tolerance only has to
    # absorb floating-point differences between numpy/BLAS builds.  The
    # model-based B2 loop is smooth (no chattering), so such differences stay
    # tiny: 2 %.  The TDE loops with the paper's Mbar chatter at half the
    # sampling rate (Lemma 1 violated), where rounding differences can shift
    # the oscillation sample by sample; the RMSE, an average over 2000
    # samples, still moves by well under 10 %: 10 %.
    m = _m(quick_study, law, case)
    rel = 0.02 if law is Law.MODEL else 0.10
    np.testing.assert_allclose(m.rmse, QUICK_RMSE[(law, case)], rtol=rel)


def test_quick_ordering(quick_study):
    """Pin the qualitative findings of the quick run (L = 1 ms, paper Mbar and J)."""
    for case in (1, 2):
        m = {law: _m(quick_study, law, case) for _, law in TABLE2_METHODS}
        # At L = 1 ms with Mbar = diag(0.35, 0.05) and J = 440 (J L = 0.44) the
        # proposed law chatters hardest: its chattering index is over 5x that of
        # [23] (measured: 8864 vs 929 N m/s on joint 1 in case 1).
        assert np.all(m[Law.PROPOSED].chattering > 5 * m[Law.TDE].chattering)
        # ... and so it tracks worse than the reconstruction of [23] on both joints.
        assert np.all(m[Law.PROPOSED].rmse > m[Law.TDE].rmse)
        # The model-based stand-in B2 has no disturbance estimate: the Sec. 5
        # disturbance (up to ~14 N m on a joint with M22 = 0.08 kg m^2) makes its
        # joint-2 error the largest, while its torque stays smooth.
        assert m[Law.MODEL].rmse[1] > m[Law.PROPOSED].rmse[1]
        assert np.all(m[Law.MODEL].chattering < m[Law.TDE].chattering)
        # B1 and [23] share the TDE part; joint 2 never saturates for them, so
        # the joint-2 auxiliary state stays at zero and their joint-2 errors
        # differ only through the inertial coupling with joint 1 (measured:
        # 1e-5 relative); 0.1 % would catch a joint-2 auxiliary state that moves.
        np.testing.assert_allclose(m[Law.AUX].rmse[1], m[Law.TDE].rmse[1], rtol=1e-3)
        assert m[Law.TDE].saturation_time[1] == 0.0


def test_quick_saturation_time_rough_size(quick_study):
    # Joint 1 saturates whatever the law: the ideal torque exceeds +15 N m for
    # ~19 % of each 2 s period.  In 2 s the quick runs saturate 0.55-1.5 s
    # (measured 0.553 .. 1.452 s): pin the band with a margin of ~10 %.
    for case in (1, 2):
        for _, law in TABLE2_METHODS:
            st = _m(quick_study, law, case).saturation_time[0]
            assert 0.5 <= st <= 1.6, (law, case, st)


def test_quick_study_has_exactly_the_planned_runs(quick_study):
    planned = {k for g in study_groups(Settings.quick_settings()) for k in g.keys()}
    assert set(quick_study.records) == planned
    assert set(quick_study.timings) == {g.key for g in study_groups(Settings.quick_settings())}


def test_a_missing_run_raises(quick_study):
    # The quick study has no coarse-period runs: asking for one is an error
    # naming the run, not a row of dashes.
    with pytest.raises(MissingRunError, match=r'coarse/proposed case1.*--quick'):
        quick_study.get(Reading.COARSE, Law.PROPOSED, Case.LARGER_GAIN)
    # B2 has no Mbar, so no Lemma 1 variant exists in any study.
    key = RunKey(GroupId(Reading.MAIN, Law.MODEL),
                 MemberId(Case.LARGER_GAIN, Variant.MBAR_LEMMA1))
    with pytest.raises(LookupError):
        quick_study[key]
    # a record knows its horizons: metrics at another T are an error too
    rec = quick_study.get(Reading.MAIN, Law.PROPOSED, Case.LARGER_GAIN)
    assert sorted(rec.metrics) == [1.0, 2.0]
    with pytest.raises(LookupError, match='T = 5.0'):
        rec.at(5.0)


def test_study_laws_are_registry_laws():
    for law in Law:
        assert law.value in law_names()
        assert law.label == get_law(law.value).label
    # the TDE laws carry an Mbar, the model-based stand-in does not
    assert [law for law in Law if not law.uses_mbar] == [Law.MODEL]


def test_group_plan_full_and_reduced():
    full = study_groups(Settings())
    # 4 main + 3 gravity + 6 ablations + 4 coarse + recommended
    assert len(full) == 18
    assert len({g.key for g in full}) == len(full)
    assert [g.key.reading for g in study_groups(Settings.quick_settings())] == [Reading.MAIN] * 4
    assert len(study_groups(replace(Settings(), ablations=False))) == 4


def _signature(cfg):
    """Return what simulate_batch requires to be equal across a batch, but the duration."""
    spec = get_law(cfg.law)
    params = vars(spec.params(cfg))
    options = tuple(sorted((k, str(v)) for k, v in params.items()
                           if not isinstance(v, np.ndarray)))
    return (cfg.law, tuple(cfg.joints), cfg.control_period, cfg.limits,
            cfg.simulation.substeps, str(cfg.plant.gravity), str(cfg.plant.friction), options)


def test_every_group_of_the_full_study_forms_a_batch():
    # A shipped config that changes an option string (e.g. options.u_prev) would
    # make simulate_batch refuse a group only after minutes of earlier groups;
    # building the batched controllers catches it at once.
    s = Settings()
    shipped = ShippedConfigs.load()
    for g in study_groups(s):
        configs = [member_config(g, m, s, shipped) for m in g.members]
        build_controller(configs[0], model=build_model(configs[0]), batch=configs)
        assert {c.law for c in configs} == {g.key.law.value}
        assert {c.control_period for c in configs} == {g.period}
        assert len({_signature(c) for c in configs}) == 1


def test_no_two_groups_could_share_a_batch():
    # The fewest simulate_batch calls: two groups whose members all have the
    # same batch signature (law, period, limits, options, plant modes) could be
    # one batch (run at the longer duration and truncated); none may.
    s = Settings()
    shipped = ShippedConfigs.load()
    sigs = {}
    for g in study_groups(s):
        sigs[g.key] = _signature(member_config(g, g.members[0], s, shipped))
    for a, b in combinations(sigs, 2):
        assert sigs[a] != sigs[b], (str(a), str(b))
    # ... and the signature is what the batch really requires: merging two
    # groups that differ in it is refused by the core.
    groups = {g.key: g for g in study_groups(s)}
    main = groups[GroupId(Reading.MAIN, Law.PROPOSED)]
    other = groups[GroupId(Reading.COMPENSATION_DERIVED, Law.PROPOSED)]
    merged = [member_config(main, main.members[0], s, shipped),
              member_config(other, other.members[0], s, shipped)]
    merged[1] = merged[1].with_params({'simulation.duration': merged[0].simulation.duration})
    with pytest.raises(ConfigError, match='compensation'):
        build_controller(merged[0], model=build_model(merged[0]), batch=merged)


def test_member_configs():
    s = Settings()
    shipped = ShippedConfigs.load()
    groups = {g.key: g for g in study_groups(s)}
    main = groups[GroupId(Reading.MAIN, Law.PROPOSED)]
    c1 = member_config(main, MemberId(Case.LARGER_GAIN), s, shipped)
    assert c1.control_period == s.period and c1.simulation.duration == s.duration
    assert tuple(c1.gains.mbar) == (0.35, 0.05) and tuple(c1.gains.j) == (440.0, 440.0)
    alt = member_config(main, MemberId(Case.LARGER_GAIN, Variant.MBAR_LEMMA1_J_ALT), s,
                        shipped)
    assert tuple(alt.gains.mbar) == s.mbar_lemma1 and tuple(alt.gains.j) == (s.j_alt,) * 2
    assert alt.changed(c1) == ('gains.mbar', 'gains.j')
    printed = member_config(main, MemberId(Case.SMALLER_GAIN, Variant.DIST_PRINTED), s,
                            shipped)
    assert printed.disturbance.type == 'paper_simulation_as_printed'
    assert tuple(printed.gains.k2) == (10.0, 10.0)
    # recommended.yaml keeps its own options and takes the K2 of each case
    rec = groups[GroupId(Reading.RECOMMENDED, Law.PROPOSED)]
    r1, r2 = (member_config(rec, m, s, shipped) for m in rec.members)
    assert r1.options.compensation == 'derived' and r1.options.u_prev == 'measured'
    assert tuple(r1.gains.k2) == (20.0, 20.0) and tuple(r2.gains.k2) == (10.0, 10.0)
    assert r1.control_period == s.coarse_period
    assert r2.changed(r1) == ('gains.k2',)
