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

from lemsim.contract import COMPARISON_VARS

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

    def declared(name: str, values: object, coords: dict | None = None) -> xr.DataArray:
        dims, data, attrs = COMPARISON_VARS[name].variable(values)
        return xr.DataArray(data, dims=dims, coords=coords, attrs=attrs)

    for name, edges in BINS.items():
        centres = 0.5 * (edges[1:] + edges[:-1])
        data[f"pdf_{name}"] = declared(
            f"pdf_{name}",
            np.stack([pdf(lat[name], edges), pdf(dem[name], edges)]),
            {"method": ["lattice", "dem"], f"bin_{name}": centres},
        )
        test = sps.ks_2samp(lat[name], dem[name])
        data[f"ks_{name}"] = declared(f"ks_{name}", test.statistic)
        data[f"ks_pvalue_{name}"] = declared(f"ks_pvalue_{name}", test.pvalue)
    ratio = [lat["f_t_over_f_n"], dem["f_t_over_f_n"]]
    data["mean_ft_over_fn"] = declared("mean_ft_over_fn", [float(np.mean(r)) for r in ratio])
    data["median_ft_over_fn"] = declared("median_ft_over_fn",
                                         [float(np.median(r)) for r in ratio])  # fmt: skip
    data["correlation_f_n"] = declared(
        "correlation_f_n", float(np.corrcoef(lattice_fn[il], dem_fn[idm])[0, 1])
    )
    betas = []
    for fn in (lattice_fn[il], dem_fn[idm]):
        push = fn[fn > 0]
        betas.append(exponential_tail(push / push.mean()))
    data["tail_beta"] = declared("tail_beta", [b[0] for b in betas])
    data["tension_fraction"] = declared(
        "tension_fraction", [float(np.mean(lattice_fn[il] < 0)), float(np.mean(dem_fn[idm] < 0))]
    )
    data["tail_r2"] = declared("tail_r2", [b[1] for b in betas])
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
