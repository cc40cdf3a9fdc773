"""
The files and text of ``tdectl tune``: the tuned parameter file and the summary.

The tuned file is a normal ROS 2 parameter file (``/**: ros__parameters:``)
that ``tdectl check-gains``, ``tdectl simulate`` and every node's
``--params-file`` read; it holds the parameters of the input file (with the
``--set`` overrides and the tuned gains applied), in the order of the
parameter table, under a comment header saying how it was found.
"""

from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, TYPE_CHECKING

import numpy as np

from ..core.config import load_params_file, param_table

if TYPE_CHECKING:  # pragma: no cover
    from .tune import Evaluation, TuneResult

__all__ = ['summary_text', 'write_tuned', 'params_document']


def _fmt(values: Any) -> str:
    if isinstance(values, (list, tuple)):
        return '[' + ', '.join(f'{float(v):.6g}' for v in values) + ']'
    return f'{float(values):.6g}'


def _score(e: Optional['Evaluation']) -> str:
    if e is None:
        return '-'
    text = f'{e.score:.4g}'
    return text + (f' ({e.diverged} diverged)' if e.diverged else '')


def _joint_means(e: Optional['Evaluation']) -> str:
    if e is None:
        return '-'
    with np.errstate(invalid='ignore', divide='ignore'):
        rmse = np.nanmean(e.rmse_settled, axis=0) * 1e3
        ratio = np.nanmean(e.chattering / e.chattering_ideal, axis=0)
    return (' / '.join(f'{v:.2f}' for v in rmse) + ' mrad; C/C_ideal '
            + ' / '.join(f'{v:.2f}' for v in ratio))


def header_lines(result: 'TuneResult', source: str,
                 overrides: Optional[Mapping[str, Any]] = None) -> List[str]:
    """Return the comment lines that say how the file was found."""
    import cmaes
    s = result.settings
    tuned = result.get('tuned')
    sets = ''.join(f' --set {k}={v}' for k, v in (overrides or {}).items())
    lines = [
        f'Tuned by `tdectl tune` from {source}{sets} (law {result.base.law}, control period '
        f'{result.base.control_period:g} s, {result.duration:g} s runs).',
        f'Objective: {s.objective.text()}.',
        f'Plants: {s.robust} perturbed plants ({_plants_text(result)}); '
        f'tuning seed {s.seed}, held-out seed {s.heldout}.',
        f'Search: CMA-ES (cmaes {cmaes.__version__}), population {s.population}, step '
        f'{s.sigma:g} of each range, seed {s.seed}; budget {s.budget}: {result.evaluated} '
        f'candidates simulated, {result.refused} refused, {result.generations} generations, '
        f'{result.restarts} restart(s); {result.stop_reason}.',
        f'Tuned gains: {", ".join(result.space.gains)}; admissible region: '
        f'{result.region.text()}; every rule of the parameter table (p1 > 0.5, J > 0.5, '
        f'0 < mu < 1 among them); rate gains K L <= {s.max_rate:g}.',
    ]
    if tuned is not None and tuned.lemma1 is not None:
        rep = tuned.lemma1
        q = ', '.join(f'{v:+.3f}' for v in rep.worst_q_radius)
        lines.append(f'Lemma 1 of the result: max spectral radius {rep.max_spectral_radius:.4f} '
                     f'(margin {1.0 - rep.max_spectral_radius:.4f} to 1) at q = [{q}] rad over '
                     'that workspace; check with `tdectl check-gains FILE --where trajectory`.')
        if result.wide_lemma1 is not None:
            lines.append(f'Over the whole workspace [-pi, pi]^n: max spectral radius '
                         f'{result.wide_lemma1.max_spectral_radius:.4f}.')
    for sc in result.scored:
        name = {'tuned': 'this file', 'input': f'the input {source}'}.get(sc.label, sc.label)
        note = f' [outside the region: {sc.outside}]' if sc.outside else ''
        lines.append(f'Score of {name}: {_score(sc.tuning)} on the tuning plants, '
                     f'{_score(sc.heldout)} on the held-out plants{note}.')
    if not result.scored:
        lines.append(f'Score of this file on the tuning plants: {result.best_score:.4g} '
                     '(the final scoring was interrupted).')
    return lines


def _plants_text(result: 'TuneResult') -> str:
    from .variations import parse_vary
    return parse_vary(result.settings.perturb).text()


def summary_text(result: 'TuneResult', source: str) -> str:
    """Return the summary ``tdectl tune`` prints."""
    s = result.settings
    rate = result.evaluated / result.search_seconds if result.search_seconds > 0 else 0.0
    lines = [
        f'tdectl tune: law {result.base.law}, {result.evaluated} candidates simulated, '
        f'{result.refused} refused, {result.generations} generations; {result.stop_reason}',
        f'back end: {result.runner}',
        f'objective: {s.objective.text()}',
        f'plants: {s.robust} ({_plants_text(result)}), tuning seed {s.seed}, held-out seed '
        f'{s.heldout}',
        f'admissible: {result.region.text()}; table rules; K L <= {s.max_rate:g}',
        f'search: {result.search_seconds:.1f} s wall, {rate:.2f} candidates/s; '
        f'{result.chunks} chunks, {result.chunk_cpu_seconds:.1f} s CPU in them; whole run '
        f'{result.seconds:.1f} s wall, {result.cpu_seconds:.1f} s CPU in this process',
    ]
    if result.best is None:
        lines.append('no admissible candidate was simulated')
        return '\n'.join(lines)
    lines.append('tuned gains: ' + ', '.join(f'{k} {_fmt(v)}' for k, v in
                                             result.best.overrides.items()))
    if result.scored:
        width = max(len(sc.label) for sc in result.scored)
        lines.append(f'{"":{width}}  {"tuning":>10}  {"held-out":>10}  {"rho":>6}  held-out '
                     'mean RMSE(t >= settle) per joint')
        for sc in result.scored:
            rho = f'{sc.lemma1.max_spectral_radius:.4f}' if sc.lemma1 is not None else '-'
            lines.append(f'{sc.label:{width}}  {_score(sc.tuning):>10}  '
                         f'{_score(sc.heldout):>10}  {rho:>6}  {_joint_means(sc.heldout)}')
    else:
        lines.append(f'best score on the tuning plants: {result.best_score:.4g} (final scoring '
                     'interrupted)')
    return '\n'.join(lines)


def params_document(cfg_params: Mapping[str, Any], keys: List[str]) -> Dict[str, Any]:
    """Return ``{'/**': {'ros__parameters': nested}}`` of ``keys`` (table order)."""
    nested: Dict[str, Any] = {}
    for key in keys:
        node = nested
        parts = key.split('.')
        for part in parts[:-1]:
            node = node.setdefault(part, {})
        node[parts[-1]] = cfg_params[key]
    return {'/**': {'ros__parameters': nested}}


def write_tuned(path: Path, result: 'TuneResult', *, source: Path,
                overrides: Mapping[str, Any]) -> None:
    """Write the tuned parameter file (module docstring) to ``path``."""
    import yaml
    assert result.best is not None and result.best.config is not None
    cfg = result.best.config
    wanted = set(load_params_file(source)) | set(overrides) | set(result.best.overrides) | {
        'law', 'control_period'}
    keys = [spec.name for spec in param_table() if spec.name in wanted]
    body = yaml.dump(params_document(cfg.to_params(keys), keys), Dumper=_dumper(),
                     sort_keys=False, width=99)
    head = ''.join(f'# {line}\n' for text in header_lines(result, str(source), overrides)
                   for line in _wrap(text))
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(head + body)


def _dumper():
    import yaml

    class Dumper(yaml.SafeDumper):
        """Mappings as blocks, lists inline (``[0.25, 0.035]``), as the shipped files."""

    def flow_list(dumper, data):
        return dumper.represent_sequence('tag:yaml.org,2002:seq', data, flow_style=True)

    Dumper.add_representer(list, flow_list)
    return Dumper


def _wrap(text: str, width: int = 95) -> List[str]:
    import textwrap
    return textwrap.wrap(text, width=width, subsequent_indent='  ') or ['']
