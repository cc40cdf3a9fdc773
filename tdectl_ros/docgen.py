"""
Documents generated from a template: prose in named blocks, every number a named field.

``tdectl reproduce`` (``docs/reproduction.md``) and ``tdectl anticipation``
(``docs/anticipation.md``) write their documents this way.  A template file
holds blocks; a line ``%% name`` starts one, text before the first marker is a
comment.  Each block is a :class:`string.Template` whose ``${field}`` s are
filled by the generator from the numbers of its run; :class:`Filler` fills a
block with exactly its fields (a missing or an unused one raises), so nothing
is left unfilled and nothing computed is silently dropped.

The check the tests of such documents run lives here too: render the document
from a run whose numbers are all NaN (:func:`nanize`), then
:func:`typed_digits` lists whatever digits remain once the explicitly allowed
ones are removed: those were typed into the template or into the code that
fills it, not produced by the run.
"""

from dataclasses import fields, is_dataclass, replace
from enum import Enum
import re
from string import Template
from typing import Any, Dict, List, Mapping, Sequence, Tuple

import numpy as np

__all__ = ['MARKER', 'SENTINEL_INT', 'Filler', 'nanize', 'read_blocks', 'template_fields',
           'typed_digits']

#: The line that starts a block.
MARKER = re.compile(r'^%% (\w+)$', re.MULTILINE)

#: What :func:`nanize` makes of every integer (recognised by :func:`typed_digits`).
SENTINEL_INT = 987654321

# One object for every NaN: dicts keyed by floats collapse to one key, as NaN != NaN.
_NAN = float('nan')


def read_blocks(text: str, expected: Sequence[str], source: str) -> Dict[str, str]:
    """
    Split a template into its blocks (``name -> text``).

    Blocks lose their leading and trailing blank lines, except ``document``,
    which ends with one newline.

    Raises
    ------
    ValueError
        If the blocks are not exactly ``expected`` (``source`` names the file).

    """
    parts = MARKER.split(text)
    blocks = {name: body.strip('\n') for name, body in zip(parts[1::2], parts[2::2])}
    blocks['document'] = blocks.get('document', '') + '\n'
    if sorted(blocks) != sorted(expected):
        raise ValueError(f'{source}: expected the blocks {sorted(expected)}, got '
                         f'{sorted(blocks)}')
    return blocks


def template_fields(block: str) -> Tuple[str, ...]:
    """Return the names of the ``${field}`` s of a block, in order, without repeats."""
    names = [m.group('named') or m.group('braced')
             for m in Template.pattern.finditer(block) if m.group('named') or m.group('braced')]
    return tuple(dict.fromkeys(names))


class Filler:
    """Fill the blocks of one template strictly: exactly the fields each block names."""

    def __init__(self, blocks: Mapping[str, str], source: str):
        self.blocks = blocks
        self.source = source

    def __call__(self, name: str, **values: str) -> str:
        """Return block ``name`` with its fields replaced by ``values``."""
        block = self.blocks[name]
        wanted = set(template_fields(block))
        if wanted != set(values):
            raise ValueError(f'{self.source}, block {name!r}: expected the fields '
                             f'{sorted(wanted)}, got {sorted(values)}')
        return Template(block).substitute(values)


def nanize(x: Any) -> Any:
    """
    Return ``x`` with every float NaN and every integer :data:`SENTINEL_INT` (recursively).

    Strings, booleans, enums and ``None`` are kept; dataclasses (their init
    fields), mappings (keys too), named tuples, tuples, lists and numpy arrays
    are rebuilt.

    Raises
    ------
    TypeError
        For any other type (a new field type must get a rule, not be skipped).

    """
    if x is None or isinstance(x, (bool, np.bool_, str, Enum)):
        return x
    if isinstance(x, (float, np.floating)):
        return _NAN
    if isinstance(x, (int, np.integer)):
        return SENTINEL_INT
    if isinstance(x, np.ndarray):
        if x.dtype.kind == 'f':
            return np.full_like(x, np.nan)
        if x.dtype.kind in 'iu':
            return np.full_like(x, SENTINEL_INT)
        if x.dtype.kind == 'b':
            return x
        raise TypeError(f'nanize: no rule for arrays of {x.dtype}')
    if is_dataclass(x) and not isinstance(x, type):
        return replace(x, **{f.name: nanize(getattr(x, f.name)) for f in fields(x) if f.init})
    if isinstance(x, Mapping):
        return {nanize(k): nanize(v) for k, v in x.items()}
    if isinstance(x, tuple) and hasattr(x, '_fields'):
        return type(x)(*(nanize(v) for v in x))
    if isinstance(x, (tuple, list)):
        return type(x)(nanize(v) for v in x)
    raise TypeError(f'nanize: no rule for {type(x).__name__}')


def typed_digits(text: str, allowed: Sequence[str], context: int = 20) -> List[str]:
    """
    Return each run of digits left in ``text`` once the allowed ones are gone.

    ``nan`` and :data:`SENTINEL_INT` are removed first, then every match of
    the regular expressions ``allowed``; each remaining run of digits is
    returned with ``context`` characters around it.
    """
    text = text.replace('nan', '_').replace(str(SENTINEL_INT), '_')
    for pattern in allowed:
        text = re.sub(pattern, '_', text)
    return [text[max(0, m.start() - context):m.end() + context]
            for m in re.finditer(r'\d+', text)]
