"""
What the paper prints, kept apart from everything we compute.

Liu, Wang and Yang, Sec. 5: two simulation cases (the "larger" and the
"smaller" feedback gain), Table II (torque quality, saturation time and MAPE
per method and joint) and the formulas we read differently from their print.
The cells of Table II are the printed strings, so nothing is rounded; a test
compares them with the paper's text.
"""

from dataclasses import dataclass
from enum import IntEnum
from typing import NamedTuple, Tuple

__all__ = ['Case', 'PaperCell', 'Paper', 'PAPER', 'PAPER_TABLE2']


class Case(IntEnum):
    """The two simulation cases of Sec. 5 (they differ in the gain K2)."""

    LARGER_GAIN = 1
    SMALLER_GAIN = 2

    @property
    def gain(self) -> str:
        """Return the label of the case in the paper's Table II."""
        return 'Larger gain' if self is Case.LARGER_GAIN else 'Smaller gain'

    @property
    def config(self) -> str:
        """Return the name of the shipped configuration of the case."""
        return f'paper_case{self.value}'


class PaperCell(NamedTuple):
    """One row of Table II: a method's joint in one case, as printed."""

    gain: str
    method: str
    joint: int
    torque: str
    saturation_time: str    # s
    mape: str               # %


#: Table II of the paper, cell by cell, as printed.
PAPER_TABLE2: Tuple[PaperCell, ...] = (
    PaperCell('Larger gain', '[23]', 1, 'Severe chattering', '2.0497', '175.0475'),
    PaperCell('Larger gain', '[23]', 2, 'Severe chattering', '0.0083', '25.9561'),
    PaperCell('Larger gain', '[37]', 1, 'Small chattering', '2.4472', '40.8751'),
    PaperCell('Larger gain', '[37]', 2, 'Small chattering', '0.0000', '5.7522'),
    PaperCell('Larger gain', 'Proposed', 1, 'Smooth', '1.9732', '13.9512'),
    PaperCell('Larger gain', 'Proposed', 2, 'Smooth', '0.0000', '4.3447'),
    PaperCell('Smaller gain', '[23]', 1, 'Small chattering', '3.0202', '177.1326'),
    PaperCell('Smaller gain', '[23]', 2, 'Small chattering', '0.0529', '180.7400'),
    PaperCell('Smaller gain', '[37]', 1, 'Smooth', '2.0404', '60.5572'),
    PaperCell('Smaller gain', '[37]', 2, 'Smooth', '0.0000', '7.7787'),
    PaperCell('Smaller gain', 'Proposed', 1, 'Smooth', '1.7922', '17.1934'),
    PaperCell('Smaller gain', 'Proposed', 2, 'Smooth', '0.0000', '6.7811'),
)


@dataclass(frozen=True)
class Paper:
    """
    The paper's facts the reproduction quotes.

    Attributes
    ----------
    table2 : tuple of PaperCell
        Table II.
    disturbance_printed, disturbance_read : str
        The joint-1 disturbance term of Sec. 5 as printed (a constant) and
        as we read it (a function of time).
    gravity_printed, gravity_corrected : str
        The first gravity component of Eq. (45) as printed, and that of the
        point-mass arm whose M and C the paper prints.
    ref23 : str
        Our identification of the paper's ref. [23].

    """

    table2: Tuple[PaperCell, ...] = PAPER_TABLE2
    disturbance_printed: str = '4 sin(3 Pi)'
    disturbance_read: str = '4 sin(3 pi t)'
    gravity_printed: str = '(m1 + m2) r1^2 g cos(q2)'
    gravity_corrected: str = '(m1 + m2) r1 g cos(q1) + m2 r2 g cos(q1 + q2)'
    ref23: str = 'Brahmi et al. 2018'

    def cell(self, case: Case, method: str, joint: int) -> PaperCell:
        """
        Return the Table II cell of ``method`` (``'[23]'``, ``'[37]'``, ``'Proposed'``).

        Raises
        ------
        LookupError
            If Table II has no such cell.

        """
        for c in self.table2:
            if c.gain == case.gain and c.method == method and c.joint == joint:
                return c
        raise LookupError(f'Table II: expected a cell for ({case.gain!r}, {method!r}, joint '
                          f'{joint}), got none')


#: The paper as printed.
PAPER = Paper()
