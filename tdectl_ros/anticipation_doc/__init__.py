"""
``tdectl anticipation``: ``docs/anticipation.md``, law ``anticipating`` against the bound.

* :mod:`.study`: what runs (:class:`Settings`): the cases of
  :mod:`tdectl_ros.analysis.anticipation` with the reactive laws and this
  law, each case's physical-limit bound (:mod:`tdectl_ros.bound`), the
  ablation and the Monte-Carlo study with a bound per draw;
  :func:`run_study`;
* :mod:`.document`: the document from the template ``template.md`` (the
  method section is the law's module docstring), the verdict and the tables;
* :mod:`.figures`: the figures;
* :func:`run_anticipation`: the command (``tdectl_ros.cli`` parses the
  arguments).
"""

from .document import render_doc, verdict
from .figures import write_figures
from .run import run_anticipation
from .study import (BoundRecord, CaseRecord, CaseSeries, LawRecord, MonteCarloRecord, run_study,
                    RunInfo, Settings, Study)

__all__ = ['BoundRecord', 'CaseRecord', 'CaseSeries', 'LawRecord', 'MonteCarloRecord',
           'RunInfo', 'Settings', 'Study', 'render_doc', 'run_anticipation', 'run_study',
           'verdict', 'write_figures']
