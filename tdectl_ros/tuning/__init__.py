"""
Robust gain tuning and Monte-Carlo studies on the batch simulator (tune, study).

* :mod:`.variations`: seeded perturbations of a configuration (the ``--vary`` /
  ``--perturb`` spec);
* :mod:`.space`: the gains searched and the admissible region (parameter
  table, proof conditions, Lemma 1 with a margin);
* :mod:`.objective`: what the tuning minimises;
* :mod:`.chunks`: batch chunks, the unit of work, evaluated by a pure function;
* :mod:`.backends`: where chunks run (in process, a local Dask cluster, a
  Dask scheduler), with identical results;
* :mod:`.tune`, :mod:`.study`, :mod:`.output`: the two commands.

Importing this package needs numpy and PyYAML only; CMA-ES (``cmaes``, the
``tune`` extra) and Dask (the ``scale`` extra) are imported when used.
"""
