"""
Filling a void in a DEM: two scales chosen by spatial cross-validation
======================================================================

Cut a square void into the USGS jacksboro fault DEM that matplotlib ships
and fill it two ways:

- :class:`~rmr_sklearn.RMRegressor` with its defaults (2000 features): one
  weight scale, chosen for the detail between the samples;
- :class:`~rmr_sklearn.RMRegressorCV` over a two-block mapping of
  Gaussian-kernel features (coarse ones that carry the shape across the
  void, fine ones for detail), whose scales and per-block penalties are
  chosen by :class:`~rmr_sklearn.BlockKFold` folds: whole regions held out,
  as a void holds them out, and only regions with data on every side
  (``test_blocks="interior"``), as around a void. The choice is among the
  candidates within 2% of the best RMSE on random folds (the default
  ``gap_tolerance`` of block folds), so the gaps keep their accuracy.
  Nothing is tuned by hand.

The filled surface is shown beside its predictive standard deviation, which
flags where the model has no data. See :ref:`holes` for the method and the
benchmark.
"""

import warnings

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Rectangle
from scipy.interpolate import griddata

from rmr_sklearn import BlockKFold, RMRegressor, RMRegressorCV
from rmr_sklearn.datasets import load_jacksboro_dem

dem = load_jacksboro_dem()
rows, cols = dem.grid_shape
# A window of 87 x 61 cells with half of them kept, as a sparse survey.
window = np.arange(rows * cols).reshape(rows, cols)[100:161, 150:237].ravel()
rng = np.random.RandomState(0)
keep = window[rng.uniform(size=window.size) < 0.5]
X, z = dem.data[keep], dem.target[keep]

# A void of 16 x 16 cells; a random 10% of the other points are held out as
# gaps between the samples.
low, span = X.min(axis=0), np.ptp(X, axis=0)
corner, side = low + [0.4, 0.35] * span, 16 * abs(dem.data[1, 0] - dem.data[0, 0])
void = np.all((X >= corner) & (X < corner + side), axis=1)
gaps = ~void & (rng.uniform(size=len(z)) < 0.1)
train = ~void & ~gaps

one_scale = RMRegressor(random_state=0).fit(X[train], z[train])
two_scales = RMRegressorCV(
    n_components=[(500, 1500)],
    weight_distribution="normal",
    cv=BlockKFold(spacing=span.max() / 8, random_state=0, test_blocks="interior"),
    random_state=0,
)
with warnings.catch_warnings():
    # Tiny penalties of the grid are singular for the fine block; the search
    # solves them by the minimum-norm solution and says so once.
    warnings.simplefilter("ignore")
    two_scales.fit(X[train], z[train])
print("chosen:", two_scales.best_params_)

# %%
# Error in the void and at the gaps
# ---------------------------------
# For comparison; nearest-neighbour values outside the points' convex hull.
cubic = griddata(X[train], z[train], X, method="cubic")
outside = np.isnan(cubic)
cubic[outside] = griddata(X[train], z[train], X[outside], method="nearest")
predictions = {
    "one scale": one_scale.predict(X),
    "two scales": two_scales.predict(X),
    "cubic griddata": cubic,
}
for name, predicted in predictions.items():
    errors = [
        np.sqrt(np.mean((predicted[where] - z[where]) ** 2)) for where in (void, gaps)
    ]
    print(f"{name:>14}: void RMSE {errors[0]:6.1f} m, gaps RMSE {errors[1]:5.1f} m")

# %%
# With the same number of features, the one-scale model (its weight scale
# and penalty chosen for the detail between the samples) oscillates in the
# void; the two-scale model chosen by spatial folds carries the terrain
# across it, and here fills it better than cubic interpolation. It is no
# worse between the samples, since the search chose only among candidates
# within 2% of the best at random gaps; local interpolation is still more
# accurate there (see :ref:`holes_benchmark` for several terrains and hole
# sizes).
#
# The filled surface and its standard deviation
# ---------------------------------------------
xs = np.linspace(X[:, 0].min(), X[:, 0].max(), 200)
ys = np.linspace(X[:, 1].min(), X[:, 1].max(), 170)
one_surface = one_scale.predict_grid(xs, ys)
two_surface, two_std = two_scales.predict_grid(xs, ys, return_std=True)

fig, axes = plt.subplots(1, 3, figsize=(15, 4.2), constrained_layout=True)
extent = [xs[0], xs[-1], ys[0], ys[-1]]
levels = np.percentile(z, [1, 99])
for ax, image, title, cmap, label in [
    (axes[0], one_surface, "one scale (defaults)", "terrain", "elevation (m)"),
    (axes[1], two_surface, "two scales, spatial CV", "terrain", "elevation (m)"),
    (axes[2], two_std, "its standard deviation", "magma", "std (m)"),
]:
    limits = levels if cmap == "terrain" else (None, None)
    shown = ax.imshow(
        image, extent=extent, origin="lower", cmap=cmap, vmin=limits[0], vmax=limits[1]
    )
    ax.add_patch(Rectangle(corner, side, side, fill=False, ec="w", ls="--"))
    ax.set_title(title)
    ax.set_xlabel("east (m)")
    fig.colorbar(shown, ax=ax, label=label, shrink=0.8)
axes[0].set_ylabel("north (m)")
plt.show()
