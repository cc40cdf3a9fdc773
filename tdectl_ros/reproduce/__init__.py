"""
Reproduce the paper's simulation study (Sec. 5, Table II, Figs. 3-10): ``tdectl reproduce``.

* :mod:`.paper`: what the paper prints (Table II, the cases, the formulas we
  read differently);
* :mod:`.study`: which runs exist (typed :class:`RunKey` s), batched into the
  fewest :func:`~tdectl_ros.core.simulate_batch` calls, and
  :func:`run_study`;
* :mod:`.evidence`: torque demand, Lemma 1 (through
  :mod:`tdectl_ros.core.stability`), the chattering split, the numbers of the
  configurations;
* :mod:`.tables`: Table II next to the paper's, the verdict, the sensitivity,
  guard, ablation and recommended-setting tables;
* :mod:`.figures`: the figures (through :mod:`tdectl_ros.analysis.plots`);
* :mod:`.document`: ``docs/reproduction.md`` from the template
  ``template.md``;
* :func:`run_reproduction`: the command (``tdectl_ros.cli`` parses the
  arguments).

Our default reading of what the paper leaves open (``docs/reproduction.md``
gives the reasons): L = 0.1 ms, T = 10 s, corrected gravity, the disturbance
term read as a function of time, the paper's Mbar and J, Eq. (44) as printed,
MAPE over the samples with ``|yd|`` above a guard.  Ref. [23] is
reconstructed as law ``tde_backstepping``; ref. [37] is unidentified and
replaced by two stand-ins, ``aux_backstepping`` (B1) and
``model_backstepping`` (B2).
"""

from .document import render_doc
from .evidence import (chatter_split, ChatterSplit, ConfigFacts, lemma1_evidence, Lemma1Evidence,
                       torque_demand, TorqueDemand)
from .figures import write_figures
from .paper import Case, PAPER, Paper, PAPER_TABLE2, PaperCell
from .run import run_reproduction
from .study import (Evidence, Group, GroupId, Law, member_config, MemberId, MissingRunError,
                    Reading, run_study, RunInfo, RunKey, RunRecord, Settings, ShippedConfigs,
                    Study, study_groups, Variant)
from .tables import (Check, table2_markdown, TABLE2_METHODS, table2_rows, torque_class, verdict,
                     write_table2)

__all__ = [
    'Case', 'ChatterSplit', 'Check', 'ConfigFacts', 'Evidence', 'Group', 'GroupId', 'Law',
    'Lemma1Evidence', 'MemberId', 'MissingRunError', 'PAPER', 'PAPER_TABLE2', 'Paper',
    'PaperCell', 'Reading', 'RunInfo', 'RunKey', 'RunRecord', 'Settings', 'ShippedConfigs',
    'Study', 'TABLE2_METHODS', 'TorqueDemand', 'Variant', 'chatter_split', 'lemma1_evidence',
    'member_config', 'render_doc', 'run_reproduction', 'run_study', 'study_groups',
    'table2_markdown', 'table2_rows', 'torque_class', 'torque_demand', 'verdict',
    'write_figures', 'write_table2',
]
