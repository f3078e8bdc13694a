"""Distributions and two-sample statistics of stresses and forces.

Pdfs are histograms on fixed bins (so that runs and methods share them), normalized to
integrate to 1 over the bins. The lattice-versus-DEM force comparison (docs/model.md §8, item
6) uses the pairs both methods share: f_n / <f_n>, f_t / <f_n> and ``|f_t| / f_n`` (pairs in
compression), each with the Kolmogorov-Smirnov distance between the two methods.
"""

from __future__ import annotations

import numpy as np
import xarray as xr
from scipy import stats as sps

#: Bin edges of the force comparison.
BINS = {
    "f_n": np.linspace(-2.0, 6.0, 81),
    "f_t": np.linspace(-3.0, 3.0, 61),
    "f_t_over_f_n": np.linspace(0.0, 3.0, 61),
}


def pdf(values: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Histogram density of ``values`` on ``edges`` (values outside count in the norm).

    The density integrates to the fraction of values inside the bins, so that tails cut
    by the bins are not silently renormalized away.
    """
    values = np.asarray(values, dtype=float)
    counts, _ = np.histogram(values, edges)
    if values.size == 0:
        return np.zeros(edges.size - 1)
    return counts / (values.size * np.diff(edges))


def force_samples(f_n: np.ndarray, f_t: np.ndarray) -> dict[str, np.ndarray]:
    """The three normalized force samples of the comparison, from one method's forces."""
    mean = float(np.mean(f_n))
    push = f_n > 0
    return {
        "f_n": f_n / mean,
        "f_t": f_t / mean,
        "f_t_over_f_n": np.abs(f_t[push]) / f_n[push],
    }


def compare_forces(
    lattice_pairs: np.ndarray,
    lattice_fn: np.ndarray,
    lattice_ft: np.ndarray,
    dem_pairs: np.ndarray,
    dem_fn: np.ndarray,
    dem_ft: np.ndarray,
) -> xr.Dataset:
    """Pdfs of both methods on the shared pairs, KS distances, and pair-by-pair agreement.

    Parameters
    ----------
    lattice_pairs, dem_pairs
        ``(n, 2)`` particle ids ``(p, q)``, ``p < q``, of each method's contacts.
    lattice_fn, lattice_ft, dem_fn, dem_ft
        Their forces (f_n compression positive).

    Returns
    -------
    xarray.Dataset
        ``pdf_{name}`` with dims ``(method, bin_{name})`` for f_n, f_t, f_t_over_f_n;
        ``ks_{name}`` and ``ks_pvalue_{name}``; ``mean_ft_over_fn`` and
        ``median_ft_over_fn`` per method; ``correlation_f_n`` (Pearson, pair by pair).
    """
    n = int(max(lattice_pairs.max(), dem_pairs.max())) + 1
    key_l = lattice_pairs[:, 0] * n + lattice_pairs[:, 1]
    key_d = dem_pairs[:, 0] * n + dem_pairs[:, 1]
    shared, il, idm = np.intersect1d(key_l, key_d, return_indices=True)
    if shared.size < 10:
        raise ValueError(f"only {shared.size} pairs shared by the lattice and DEM runs")
    lat = force_samples(lattice_fn[il], lattice_ft[il])
    dem = force_samples(dem_fn[idm], dem_ft[idm])
    data = {}
    for name, edges in BINS.items():
        centres = 0.5 * (edges[1:] + edges[:-1])
        dim = f"bin_{name}"
        data[f"pdf_{name}"] = xr.DataArray(
            np.stack([pdf(lat[name], edges), pdf(dem[name], edges)]),
            dims=("method", dim),
            coords={"method": ["lattice", "dem"], dim: centres},
            attrs={"units": "1", "long_name": f"pdf of {name} (normalized by <f_n>)"},
        )
        test = sps.ks_2samp(lat[name], dem[name])
        data[f"ks_{name}"] = xr.DataArray(
            test.statistic,
            attrs={"units": "1", "long_name": f"Kolmogorov-Smirnov distance, {name}"},
        )
        data[f"ks_pvalue_{name}"] = xr.DataArray(
            test.pvalue, attrs={"units": "1", "long_name": f"two-sample KS p-value, {name}"}
        )
    ratio = [lat["f_t_over_f_n"], dem["f_t_over_f_n"]]
    data["mean_ft_over_fn"] = xr.DataArray(
        [float(np.mean(r)) for r in ratio], dims="method",
        attrs={"units": "1", "long_name": "mean |f_t| / f_n over pairs in compression"},
    )  # fmt: skip
    data["median_ft_over_fn"] = xr.DataArray(
        [float(np.median(r)) for r in ratio], dims="method",
        attrs={"units": "1", "long_name": "median |f_t| / f_n over pairs in compression"},
    )  # fmt: skip
    data["correlation_f_n"] = xr.DataArray(
        float(np.corrcoef(lattice_fn[il], dem_fn[idm])[0, 1]),
        attrs={"units": "1", "long_name": "Pearson correlation of f_n, pair by pair"},
    )
    betas = []
    for fn in (lattice_fn[il], dem_fn[idm]):
        push = fn[fn > 0]
        betas.append(exponential_tail(push / push.mean()))
    data["tail_beta"] = xr.DataArray(
        [b[0] for b in betas], dims="method",
        attrs={"units": "1", "long_name": "beta of P(f) ~ exp(-beta f/<f>) on [1, 3] <f>, "
               "pairs in compression normalized by their mean"},
    )  # fmt: skip
    data["tension_fraction"] = xr.DataArray(
        [float(np.mean(lattice_fn[il] < 0)), float(np.mean(dem_fn[idm] < 0))], dims="method",
        attrs={"units": "1", "long_name": "fraction of the shared pairs in tension (f_n < 0)"},
    )  # fmt: skip
    data["tail_r2"] = xr.DataArray(
        [b[1] for b in betas], dims="method",
        attrs={"units": "1", "long_name": "r^2 of the exponential tail fit"},
    )  # fmt: skip
    ds = xr.Dataset(data)
    ds.attrs.update(
        n_shared_pairs=int(shared.size),
        n_lattice_only=int(key_l.size - shared.size),
        n_dem_only=int(key_d.size - shared.size),
    )
    return ds


def exponential_tail(x: np.ndarray, lo: float = 1.0, hi: float = 3.0) -> tuple[float, float]:
    """Fit ``P(x) ~ exp(-beta x)`` to the normalized forces in ``[lo, hi]``.

    Returns ``(beta, r2)`` from a least-squares line through log counts of 10 equal bins
    (empty bins left out).
    """
    edges = np.linspace(lo, hi, 11)
    density = pdf(x, edges)
    centres = 0.5 * (edges[1:] + edges[:-1])
    ok = density > 0
    slope, intercept, r, _, _ = sps.linregress(centres[ok], np.log(density[ok]))
    return -float(slope), float(r**2)
