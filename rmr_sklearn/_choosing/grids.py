"""The search grids of :class:`~rmr_sklearn.RMRegressorCV`: the values given,
checked, or the defaults around the weight-scale rule."""

from numbers import Integral, Real

import numpy as np

from rmr_sklearn._choosing.penalty import block_penalty_weights
from rmr_sklearn._choosing.weight_scale import rule_scale
from rmr_sklearn._mapping import MAPPING_DEFAULTS, block_sizes, mapping_blocks

__all__ = ["search_grid"]

# The default search of a multi-scale mapping: the finest block at the
# one-scale rule's scale times 2**k, each coarser block a ratio below the
# next; and each block k of B penalised r**(k / (B - 1)) times the first.
_FINE_STEPS = (-1, 0, 1)
_BLOCK_RATIOS = (4.0, 16.0)
_BLOCK_PENALTY_RATIOS = 10.0 ** np.arange(0, 9, 2)


def search_grid(search, n_features, total_weight):
    """The grid ``{"alpha", "n_components", "weight_scale"}`` (and
    ``"block_penalty"`` for a multi-scale mapping) of an RMRegressorCV's
    parameters ``search`` (``n_components``, ``alphas``, ``weight_scales``,
    ``block_penalties``, ``weight_distribution``) on data of ``n_features``
    columns and total sample weight ``total_weight``."""
    structure = _block_structure(search["n_components"])
    if structure is not None:
        return _block_grid(search, n_features, total_weight, structure)
    if search["block_penalties"] is not None:
        raise ValueError(
            "block_penalties weight the blocks of a multi-scale mapping; "
            f"n_components={search['n_components']!r} makes one block. Give "
            "block sizes, e.g. n_components=[(300, 1700)], or block_penalties=None."
        )
    if search["n_components"] is None:
        # Beyond n features a ridge model only rotates within n dimensions;
        # the cap keeps the search of small data small. (Weights count as
        # repeated rows, as everywhere.)
        top = min(MAPPING_DEFAULTS["n_components"], max(10, round(total_weight)))
        n_components = sorted({max(1, round(top * i / 10)) for i in range(1, 11)})
    else:
        n_components = _checked(
            search["n_components"], "n_components", integer=True, positive=True
        )
    if search["weight_scales"] is None:
        centre = rule_scale(
            total_weight,
            n_features,
            max(n_components),
            search["weight_distribution"],
        )
        weight_scales = [centre * 2.0**k for k in range(-3, 3)]
    else:
        weight_scales = _checked(
            search["weight_scales"], "weight_scales", integer=False, positive=True
        )
    return {
        "alpha": _alphas(search, total_weight),
        "n_components": n_components,
        "weight_scale": weight_scales,
    }


def _alphas(search, total_weight):
    if search["alphas"] is None:
        return [total_weight * 10.0**k for k in range(-5, 3)]
    return _checked(search["alphas"], "alphas", integer=False, positive=False)


def _block_grid(search, n_features, total_weight, structure):
    """The grid of a multi-scale mapping of blocks ``structure``."""
    n_blocks = len(structure)
    if search["weight_scales"] is None:
        centre = rule_scale(
            total_weight, n_features, sum(structure), search["weight_distribution"]
        )
        weight_scales = [
            tuple(
                centre * 2.0**step / ratio ** (n_blocks - 1 - k)
                for k in range(n_blocks)
            )
            for step in _FINE_STEPS
            for ratio in _BLOCK_RATIOS
        ]
    else:
        weight_scales = [
            tuple(scale for _, scale in mapping_blocks(structure, entry))
            for entry in search["weight_scales"]
        ]
    if search["block_penalties"] is None:
        exponents = np.arange(n_blocks) / max(n_blocks - 1, 1)
        block_penalties = [
            tuple(float(v) for v in ratio**exponents) for ratio in _BLOCK_PENALTY_RATIOS
        ]
    else:
        block_penalties = []
        for entry in search["block_penalties"]:
            block_penalty_weights(structure, entry)  # its errors, if any
            block_penalties.append(tuple(float(v) for v in np.ravel(entry)))
    return {
        "alpha": _alphas(search, total_weight),
        "block_penalty": block_penalties,
        "n_components": [structure],
        "weight_scale": weight_scales,
    }


def _block_structure(n_components):
    """The block sizes of a multi-scale search (``n_components`` a list
    holding one sequence of block sizes), else None."""
    if n_components is None or isinstance(n_components, Integral):
        return None
    entries = list(n_components)
    if not any(np.ndim(entry) > 0 for entry in entries):
        return None
    structures = {tuple(block_sizes(entry)) for entry in entries}
    if len(structures) != 1 or np.ndim(entries[0]) == 0:
        raise ValueError(
            "n_components holds block structures: give exactly one, e.g. "
            "n_components=[(300, 1700)] (one pass per weight scale serves all "
            f"its penalties); got {n_components!r}. Compare structures with "
            "separate searches."
        )
    return structures.pop()


def _checked(values, name, *, integer, positive):
    """A search grid as a list of Python numbers, or an error naming the fix."""
    values = np.atleast_1d(np.asarray(values, dtype=object)).ravel().tolist()
    if not values:
        raise ValueError(f"{name} is empty: give at least one value to search.")
    kind = Integral if integer else Real
    bound = "> 0" if positive else ">= 0"
    for value in values:
        if (
            not isinstance(value, kind)
            or isinstance(value, bool)
            or not np.isfinite(value)
            or (value <= 0 if positive else value < 0)
        ):
            raise ValueError(
                f"{name} must hold {'integers' if integer else 'numbers'} "
                f"{bound}; got {value!r}."
            )
    return [int(v) if integer else float(v) for v in values]
