"""The tuning objective on hand-computed cases."""

import math

import numpy as np
import pytest

from tdectl_ros.tuning.objective import DIVERGED, Objective


def test_hand_case():
    # Two plants, two joints, default weights (1000 / rad, 10):
    #   plant 1: 1000 * 0.010 + 1000 * 0.002 + 10 * (50 / 40 - 1) + 10 * 0    = 10 + 2 + 2.5 = 14.5
    #   plant 2: 1000 * 0.020 + 1000 * 0.004 + 10 * 0 + 10 * (100 / 50 - 1)   = 20 + 4 + 10  = 34.0
    #   score = (14.5 + 34.0) / 2 = 24.25  (joint 2 of plant 1 and joint 1 of plant 2 chatter
    #   less than the ideal torque: no penalty, and no reward)
    rmse = np.array([[0.010, 0.002], [0.020, 0.004]])
    chat = np.array([[50.0, 40.0], [30.0, 100.0]])
    ideal = np.array([[40.0, 50.0], [40.0, 50.0]])
    obj = Objective()
    assert obj.per_plant(rmse, chat, ideal) == pytest.approx([14.5, 34.0])
    assert obj.score(rmse, chat, ideal) == pytest.approx(24.25)
    # other weights: 2000 / rad and no chattering penalty -> (24 + 48) / 2 = 36
    assert Objective(rmse_weight=2000.0, chatter_weight=0.0).score(rmse, chat, ideal) == \
        pytest.approx(36.0)
    # --aggregate worst: the larger plant term, 34.0; with the other weights, 48
    worst = Objective(aggregate='worst')
    assert worst.score(rmse, chat, ideal) == pytest.approx(34.0)
    assert Objective(rmse_weight=2000.0, chatter_weight=0.0, aggregate='worst').score(
        rmse, chat, ideal) == pytest.approx(48.0)
    assert worst.text().startswith('worst over the plants')
    assert Objective().text().startswith('mean over the plants')


def test_candidates_broadcast_against_the_plants_ideal_torque():
    rmse = np.full((3, 2, 2), 0.001)        # 3 candidates, 2 plants, 2 joints
    chat = np.full((3, 2, 2), 20.0)
    chat[1] = 40.0                          # candidate 1 chatters twice the ideal torque
    ideal = np.full((2, 2), 20.0)
    # candidate 0: 2 mrad per plant -> 2.0; candidate 1: 2.0 + 10 * 1 * 2 joints = 22.0
    assert Objective().score(rmse, chat, ideal) == pytest.approx([2.0, 22.0, 2.0])


def test_diverged_plant_and_floor_of_the_ideal_torque():
    obj = Objective()
    rmse = np.array([[0.001, math.nan], [0.001, 0.001]])
    chat = np.array([[10.0, 10.0], [0.5, 0.5]])
    ideal = np.array([[10.0, 10.0], [0.0, 0.0]])   # a constant reference: no variation at all
    # plant 1 diverged -> DIVERGED; plant 2: C* floored at 1 N m/s, 0.5 < 1 -> no penalty: 2.0
    assert obj.per_plant(rmse, chat, ideal) == pytest.approx([DIVERGED, 2.0])


@pytest.mark.parametrize('kwargs', [{'settle': -1.0}, {'rmse_weight': math.nan},
                                    {'reference_floor': 0.0}, {'aggregate': 'median'}])
def test_bad_weights_are_refused(kwargs):
    with pytest.raises(ValueError, match='objective: expected'):
        Objective(**kwargs)
