"""``tdectl anticipation``: run the study, write the figures and ``docs/anticipation.md``."""

from dataclasses import replace
import os
from pathlib import Path
import sys
import time
from typing import Callable, List, Optional, Union

from .document import render_doc
from .figures import write_figures
from .study import run_study, Settings
from ..analysis.plots import require_matplotlib
from ..bound._casadi import require_casadi

__all__ = ['run_anticipation']

PathLike = Union[str, Path]


def _stderr(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def run_anticipation(output: PathLike = 'anticipation', *, doc: Optional[PathLike] = None,
                     quick: bool = False, draws: Optional[int] = None, jit: bool = False,
                     figures: bool = True, log: Callable[[str], None] = _stderr,
                     settings: Optional[Settings] = None) -> List[Path]:
    """
    Run the study of law ``anticipating`` and write its document; return the files written.

    Parameters
    ----------
    output:
        Folder for the figures and the bounds' summaries (``bounds/<case>.yaml``;
        created).
    doc:
        Where to write the document; default ``docs/anticipation.md``, or
        ``<output>/anticipation.md`` with ``quick``.
    quick:
        The short check run of :meth:`Settings.quick_settings`.
    draws:
        Monte-Carlo draws (default: 200, or 3 with ``quick``).
    jit:
        Compile the bound's derivatives with the C compiler (a slower build,
        much faster solves: pays for the full study).
    figures:
        Write the PNG figures (needs matplotlib).
    log:
        Receives the progress lines (default: standard error).
    settings:
        Replaces the settings ``quick``, ``draws`` and ``jit`` describe.

    """
    t0 = time.perf_counter()
    load = os.getloadavg()[0]
    require_casadi()                # before minutes of simulation, not after
    if figures:
        require_matplotlib()
    if settings is None:
        settings = Settings.quick_settings(draws) if quick else Settings()
        if draws is not None:
            settings = replace(settings, draws=int(draws))
        settings = replace(settings, jit=jit)
    out = Path(output)
    out.mkdir(parents=True, exist_ok=True)
    study = run_study(settings, log=log, bound_dir=out / 'bounds')
    paths: List[Path] = sorted((out / 'bounds').glob('*.yaml'))
    if figures:
        log('writing figures')
        paths += write_figures(study, out)
    doc_path = Path(doc) if doc else (out / 'anticipation.md' if settings.quick
                                      else Path('docs') / 'anticipation.md')
    argv = ['tdectl anticipation', f'--output {out}'] + (['--quick'] if quick else []) \
        + ([f'--doc {doc_path}'] if doc else []) \
        + ([f'--draws {draws}'] if draws is not None else []) + (['--jit'] if jit else []) \
        + ([] if figures else ['--no-figures'])
    study = replace(study, info=replace(study.info, command=' '.join(argv),
                                        wall_time=time.perf_counter() - t0, figures=figures,
                                        load=load))
    doc_path.parent.mkdir(parents=True, exist_ok=True)
    rel = os.path.relpath(out.resolve(), doc_path.resolve().parent)
    doc_path.write_text(render_doc(study, figures_rel=Path(rel).as_posix()), encoding='utf-8')
    paths.append(doc_path)
    for p in paths:
        print(f'wrote {p}')
    print(f'the study took {study.info.wall_time:.0f} s')
    return paths
