"""``tdectl reproduce``: run the study, write Table II, the figures and the document."""

from dataclasses import replace
import os
from pathlib import Path
import sys
import time
from typing import Callable, List, Optional, Union

from .document import render_doc
from .figures import write_figures
from .study import run_study, RunInfo, Settings
from .tables import table2_rows, to_ms, write_table2
from ..analysis.plots import require_matplotlib

__all__ = ['run_reproduction']

PathLike = Union[str, Path]


def _stderr(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def run_reproduction(output: PathLike = 'reproduction', *, quick: bool = False,
                     doc: Optional[PathLike] = None, ablations: bool = True,
                     figures: bool = True, log: Callable[[str], None] = _stderr
                     ) -> List[Path]:
    """
    Run the study and write its results; print Table II and the files written.

    Parameters
    ----------
    output:
        Folder for ``table2.md``, ``table2.csv`` and the figures (created).
    quick:
        The short, coarse check run of :meth:`Settings.quick_settings`.
    doc:
        Where to write the generated document; default
        ``docs/reproduction.md``, or ``<output>/reproduction.md`` with
        ``quick``.
    ablations:
        Run the sensitivity, ablation and coarse-period batches too.
    figures:
        Write the PNG figures (needs matplotlib: without it
        :class:`~tdectl_ros.analysis.plots.MatplotlibMissing` is raised before
        the study runs).
    log:
        Receives the progress lines (default: standard error).

    Returns
    -------
    list of Path
        The files written, the document last.

    """
    t0 = time.perf_counter()
    load = os.getloadavg()[0]
    if figures:
        require_matplotlib()        # before minutes of simulation, not after
    s = Settings.quick_settings() if quick else Settings()
    if not ablations:
        s = replace(s, ablations=False)
    out = Path(output)
    out.mkdir(parents=True, exist_ok=True)
    study = run_study(s, log=log)
    note = (f'L = {to_ms(s.period)} ms, T = {s.duration:g} s' + (' (QUICK RUN)' if quick else '')
            + f'; MAPE guard {s.mape_guard:g} rad. See docs/reproduction.md.')
    paths = write_table2(table2_rows(study), out, note=note)
    if figures:
        log('writing figures')
        paths += write_figures(study, out)
    doc_path = Path(doc) if doc else (out / 'reproduction.md' if quick
                                      else Path('docs') / 'reproduction.md')
    argv = ['tdectl reproduce', f'--output {out}'] + (['--quick'] if quick else []) \
        + ([f'--doc {doc_path}'] if doc else []) + ([] if ablations else ['--no-ablations']) \
        + ([] if figures else ['--no-figures'])
    study = replace(study, info=RunInfo(command=' '.join(argv),
                                        wall_time=time.perf_counter() - t0, figures=figures,
                                        load=load))
    doc_path.parent.mkdir(parents=True, exist_ok=True)
    rel = os.path.relpath(out.resolve(), doc_path.resolve().parent)
    doc_path.write_text(render_doc(study, figures_rel=Path(rel).as_posix()))
    paths.append(doc_path)
    print(paths[0].read_text())
    for p in paths:
        print(f'wrote {p}')
    print(f'reproduction took {study.info.wall_time:.0f} s')
    return paths
