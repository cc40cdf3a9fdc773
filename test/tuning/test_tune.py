"""tdectl tune: admissible region, determinism, back ends, the output file, Ctrl-C."""

import io
from pathlib import Path
import re

import numpy as np
import pytest

pytest.importorskip('cmaes')

from tdectl_ros.cli import main  # noqa: E402
from tdectl_ros.core import Config, load_config, load_params_file  # noqa: E402
from tdectl_ros.tuning.backends import InProcessRunner, open_runner  # noqa: E402
from tdectl_ros.tuning.objective import Objective  # noqa: E402
from tdectl_ros.tuning.tune import (INTERRUPTED_EXIT, PlantSet, run_tune, score_configs,  # noqa: E402,E501
                                    tune, TuneSettings)
from tdectl_ros.tuning.variations import draw_variations, parse_vary  # noqa: E402

CONFIG_DIR = Path(__file__).resolve().parents[2] / 'config'

#: A small run: 3 generations of 8 candidates x 2 plants, 1.5 s each.
SMALL = TuneSettings(budget=24, robust=2, population=8, chunk_size=4, duration=1.5,
                     objective=Objective(settle=0.5))


class RecordingRunner(InProcessRunner):
    """The in-process runner, remembering every member it simulated."""

    def __init__(self):
        super().__init__()
        self.members = []

    def run(self, chunks, on_result=None):
        for c in chunks:
            self.members += [c.base.with_params(dict(m)) for m in c.members]
        return super().run(chunks, on_result)


def same(a, b):
    """Return whether two tuning results found and scored the same thing, bit for bit."""
    assert a.best.overrides == b.best.overrides
    assert a.best_score == b.best_score
    assert a.history == b.history
    assert (a.evaluated, a.refused, a.generations) == (b.evaluated, b.refused, b.generations)
    for x, y in zip(a.scored, b.scored):
        assert x.label == y.label
        for which in ('tuning', 'heldout'):
            ex, ey = getattr(x, which), getattr(y, which)
            assert ex.score == ey.score
            assert np.array_equal(ex.rmse_settled, ey.rmse_settled)
            assert np.array_equal(ex.chattering, ey.chattering)
    return True


def test_refused_candidates_are_never_simulated(paper_1ms):
    # The paper's Mbar violates Lemma 1: the search starts outside the region.
    runner = RecordingRunner()
    res = tune(paper_1ms, SMALL, runner=runner)
    assert res.refused > 0 and res.evaluated == SMALL.budget
    searched = runner.members[:SMALL.budget * SMALL.robust]       # the final scoring follows
    assert len(searched) == SMALL.budget * SMALL.robust
    region = res.region
    for cfg in searched:          # every simulated member is inside the admissible region
        nominal = cfg.with_params({'plant.masses': list(paper_1ms.plant.masses),
                                   'plant.lengths': list(paper_1ms.plant.lengths)})
        reason, rho = region.check(nominal)
        assert reason is None and rho <= 0.9
        assert max(cfg.gains.k1 + cfg.gains.k2 + cfg.gains.j) * cfg.control_period <= 0.5
    assert res.best.admissible and res.get('tuned').lemma1.max_spectral_radius <= 0.9
    inp = res.get('input')
    assert inp.outside.startswith('Lemma 1') and inp.lemma1.max_spectral_radius > 1.0


def test_same_seed_same_result_other_seed_other_result(recommended):
    a = tune(recommended, SMALL, runner=InProcessRunner())
    b = tune(recommended, SMALL, runner=InProcessRunner())
    assert same(a, b)
    c = tune(recommended, TuneSettings(**{**SMALL.__dict__, 'seed': 5}),
             runner=InProcessRunner())
    assert c.best.overrides != a.best.overrides


def test_chunk_size_does_not_change_the_result(recommended):
    a = tune(recommended, SMALL, runner=InProcessRunner())
    b = tune(recommended, TuneSettings(**{**SMALL.__dict__, 'chunk_size': 7}),
             runner=InProcessRunner())
    assert same(a, b)


def test_in_process_equals_two_local_dask_workers(recommended):
    pytest.importorskip('distributed')
    a = tune(recommended, SMALL, runner=InProcessRunner())
    with open_runner(workers=2) as runner:
        assert runner.workers == 2 and len(set(runner.worker_pids().values())) == 2
        b = tune(recommended, SMALL, runner=runner)
    assert same(a, b)


def test_final_scores_repeat_the_search_and_use_other_plants(recommended):
    res = tune(recommended, SMALL, runner=InProcessRunner())
    tuned = res.get('tuned')
    # The final scoring re-runs the best candidate: the same number as during the search.
    assert tuned.tuning.score == res.best_score
    assert tuned.heldout.score != tuned.tuning.score
    # Held-out plants are other plants (seed + 1).
    held = draw_variations(recommended, parse_vary(SMALL.perturb), SMALL.robust, 1)
    assert res.settings.heldout == 1
    assert held[0].overrides != draw_variations(recommended, parse_vary(SMALL.perturb),
                                                SMALL.robust, 0)[0].overrides


def test_output_file_round_trips_through_check_gains_simulate_and_the_table(tmp_path):
    out = tmp_path / 'tuned.yaml'
    text = io.StringIO()
    code = run_tune(str(CONFIG_DIR / 'recommended.yaml'), settings=SMALL, output=str(out),
                    compare=['paper_case1'], quiet=True, out=text, err=io.StringIO())
    assert code == 0
    body = out.read_text()
    head = [line for line in body.splitlines() if line.startswith('#')]
    header = ' '.join(line[1:].strip() for line in head)
    for needed in ('Objective: mean over the plants', 'budget 24', 'seed 0', 'held-out seed 1',
                   'Lemma 1 of the result', 'Score of this file', 'Score of the input',
                   'Score of paper_case1'):
        assert needed in header, needed
    loaded = load_config(out)
    assert loaded == Config.from_params(load_params_file(out))
    # the file is the configuration that was scored: re-scoring it gives the header's number
    tuned_score = float(re.search(r'Score of this file: (\S+) on the tuning plants',
                                  header).group(1))
    plants = PlantSet(0, parse_vary(SMALL.perturb),
                      tuple(draw_variations(loaded, parse_vary(SMALL.perturb), 2, 0)))
    again = score_configs(InProcessRunner(), {'file': loaded}, plants, SMALL.objective,
                          duration=1.5, chunk_size=4)['file']
    assert f'{again.score:.4g}' == f'{tuned_score:.4g}'
    assert main(['check-gains', str(out), '--where', 'trajectory']) == 0
    assert main(['simulate', '--config', str(out), '--duration', '0.1', '--quiet']) == 0
    assert 'tuned gains: gains.mbar' in text.getvalue()


def test_ctrl_c_writes_the_best_found_and_exits_130(tmp_path):
    seen = []

    def interrupt(progress):
        seen.append(progress)
        if progress.generation == 2:
            raise KeyboardInterrupt
    out = tmp_path / 'tuned.yaml'
    err = io.StringIO()
    code = run_tune(str(CONFIG_DIR / 'recommended.yaml'), settings=SMALL, output=str(out),
                    progress=interrupt, out=io.StringIO(), err=err)
    assert code == INTERRUPTED_EXIT
    done = seen[-1].evaluated
    assert 0 < done < SMALL.budget
    assert f'interrupted after {done} simulated candidates' in err.getvalue()
    assert 'the best found was written to' in err.getvalue()
    # The best after two generations is what a budget of those two generations finds.
    two = tune(load_config(CONFIG_DIR / 'recommended.yaml'),
               TuneSettings(**{**SMALL.__dict__, 'budget': done}), runner=InProcessRunner())
    assert two.generations == 2 and seen[-1].best_score == two.best_score
    loaded = load_config(out)
    assert loaded.gains == two.best.config.gains
    assert f'interrupted after {done}' in ' '.join(out.read_text().split('\n#  '))


def test_node_reads_the_tuned_file_with_params_file(tmp_path):
    rclpy = pytest.importorskip('rclpy')
    from rclpy.context import Context
    from tdectl_ros.ros.controller_node import ControllerNode
    out = tmp_path / 'tuned.yaml'
    assert run_tune(str(CONFIG_DIR / 'recommended.yaml'), settings=SMALL, output=str(out),
                    quiet=True, out=io.StringIO(), err=io.StringIO()) == 0
    context = Context()
    rclpy.init(context=context, args=['--ros-args', '--params-file', str(out)])
    try:
        node = ControllerNode(context=context)
        try:
            assert node.config is not None
            assert node.config.gains == load_config(out).gains
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
        context.destroy()   # the DDS participant too, not at garbage collection


def test_settle_must_leave_a_window(recommended):
    bad = TuneSettings(**{**SMALL.__dict__, 'objective': Objective(settle=2.0)})
    with pytest.raises(ValueError, match='settle: expected a settling time shorter'):
        tune(recommended, bad, runner=InProcessRunner())
