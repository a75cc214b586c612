"""Choosing hyperparameters, in one place.

- :mod:`.penalty`: ``alpha="auto"``, leave-one-out and GCV criteria, and the
  per-feature penalty weights of block penalties;
- :mod:`.weight_scale`: ``weight_scale="auto"``, the rule, the search plan,
  the ceiling of uniform weights and the search itself;
- :mod:`.scoring`: the scores of a whole grid from sufficient statistics
  (what :class:`~rmr_sklearn.RMRegressorCV` ranks);
- :mod:`.splitters`: :class:`~rmr_sklearn.BlockKFold` and the fold labels
  of splits that partition the rows;
- :mod:`.grids`: the search grids of :class:`~rmr_sklearn.RMRegressorCV`.

Nothing here knows estimators; the estimators call these functions. The
package imports none of its modules itself, so that the mapping can use the
rule without importing the criteria.
"""
