"""Per-run summaries and the study dataset (``results/study.nc``).

A summary holds, for one run, the pdfs of ``sigma_yy / sigma_bar`` on fixed bins over the
non-void nodes and per node class, their moments, the pdfs of the pair forces, the effective
modulus and the macroscopic stress, with length-1 grid dims ``rho_m`` (the requested value
as a label: ``"0.02"``, ..., ``"max"``), ``kp_over_km``, ``loading`` and ``seed``, so that
:func:`aggregate` is one ``xr.combine_by_coords``. The lattice-versus-DEM comparisons join
as ``comparison_*`` variables with a ``loading`` dim.

``sigma_bar`` is the lattice's mean stress, ``sum_i sigma^i_yy / N`` over every cell (void
cells included), which the virial makes ``F_top L / (N V)``: the paper's "total stress of
the lattice". It equals ``F_top / W`` up to the lattice's edge cells (``L W`` against
``N V``, below 1 % here); the ratio is kept as ``sigma_bar_over_macro``.

The stress along the loading axis names the variables: ``sigma_yy`` in 2D, ``sigma_zz`` in
3D (``pdf_sigma_zz``, ``bin_sigma_zz``, ``macro_stress_zz``, ...); the rest is the same.
"""

from __future__ import annotations

import numpy as np
import xarray as xr
from scipy import stats as sps

from lemsim import stats as lstats
from lemsim.contract import GRAIN_BIN_MERGE, STUDY_VARS, SUMMARY_VARS
from lemsim.lattice import dimension_of
from lemsim.stress import NODE_CLASSES, axial

#: Node classes of the sigma_yy pdfs: every non-void node, then each class.
CLASSES = ("all", *NODE_CLASSES[1:])


def sigma_bins(lo: float = -2.0, hi: float = 8.0, count: int = 100) -> np.ndarray:
    """Bin edges of sigma_yy / sigma_bar (config ``study.sigma_yy_bins``)."""
    if not (hi > lo and count >= 2):
        raise ValueError(f"study.sigma_yy_bins: expected lo < hi and count >= 2, got "
                         f"{lo}, {hi}, {count}")  # fmt: skip
    return np.linspace(lo, hi, count + 1)


def axis_of(ds: xr.Dataset) -> str:
    """The axial component of a run, summary or study file: ``"yy"`` (2D) or ``"zz"`` (3D).

    Read from the file's ``dimension`` (:func:`lemsim.lattice.dimension_of`).
    """
    return axial(dimension_of(ds))


def normalized_sigma(run: xr.Dataset) -> tuple[np.ndarray, np.ndarray, float]:
    """``sigma_yy / sigma_bar`` (3D: zz) of the non-void nodes, their classes, ``sigma_bar``."""
    sigma = run[f"sigma_{axis_of(run)}"].values
    bar = float(sigma.mean())
    solid = run["node_phase"].values != 0
    return sigma[solid] / bar, run["node_class"].values[solid], bar


def grain_sigma(run: xr.Dataset) -> np.ndarray:
    """``sigma^p_yy / <sigma^p_yy>`` (3D: zz) of the grains with nodes (mean over those)."""
    has = run["grain_area"].values > 0
    g = run[f"grain_sigma_{axis_of(run)}"].values[has]
    return g / g.mean()


def summarize(run: xr.Dataset, seed: int, rho_label: str, edges: np.ndarray) -> xr.Dataset:
    """The summary of one run file (module docstring; 3D names say ``zz`` for ``yy``)."""
    a = axis_of(run)
    s, cls, bar = normalized_sigma(run)
    centres = 0.5 * (edges[1:] + edges[:-1])
    pdfs, counts, moments = [], [], []
    for k in range(len(CLASSES)):
        sel = s if k == 0 else s[cls == k]
        pdfs.append(lstats.pdf(sel, edges))
        counts.append(sel.size)
        if sel.size > 2:
            moments.append([sel.mean(), sel.std(), sps.skew(sel), np.mean(sel > 3.0)])
        else:
            moments.append([np.nan] * 4)  # an empty class has no moments
    moments = np.nan_to_num(np.array(moments), nan=0.0)
    forces = lstats.force_samples(run["f_n"].values, run["f_t"].values)
    grid = {"rho_m": [rho_label], "kp_over_km": [float(run.attrs["kp_over_km"])],
            "loading": [run.attrs["loading"]], "seed": [int(seed)]}  # fmt: skip

    def field(name: str, values: object) -> tuple:
        return SUMMARY_VARS[name].variable(np.asarray(values)[(None,) * 4])

    macro = float(run[f"macro_stress_{a}"])
    data = {
        f"pdf_sigma_{a}": field(f"pdf_sigma_{a}", pdfs),
        f"count_sigma_{a}": field(f"count_sigma_{a}", counts),
        f"moment_sigma_{a}": field(f"moment_sigma_{a}", moments),
        "effective_modulus": field("effective_modulus", float(run["effective_modulus"])),
        f"macro_stress_{a}": field(f"macro_stress_{a}", macro),
        "sigma_bar_over_macro": field("sigma_bar_over_macro", bar / macro),
        "rho_m_obtained": field("rho_m_obtained", float(run.attrs["rho_m"])),
    }  # fmt: skip
    grains = f"grain_sigma_{a}" in run
    if grains:
        gs = grain_sigma(run)
        data[f"pdf_grain_sigma_{a}"] = field(f"pdf_grain_sigma_{a}",
                                             lstats.pdf(gs, edges[::GRAIN_BIN_MERGE]))  # fmt: skip
        data[f"moment_grain_sigma_{a}"] = field(
            f"moment_grain_sigma_{a}",
            [gs.mean(), gs.std(), sps.skew(gs), np.mean(gs > 3.0)] if gs.size > 2 else [0.0] * 4,
        )
    for name, fedges in lstats.BINS.items():
        data[f"pdf_{name}"] = field(f"pdf_{name}", lstats.pdf(forces[name], fedges))
    coords = {
        **grid,
        "node_class": list(CLASSES),
        "moment": ["mean", "std", "skewness", "fraction_above_3"],
        f"bin_sigma_{a}": centres,
        **(
            {
                f"bin_grain_sigma_{a}": 0.5
                * (edges[::GRAIN_BIN_MERGE][1:] + edges[::GRAIN_BIN_MERGE][:-1])
            }
            if grains
            else {}
        ),
        **{f"bin_{k}": 0.5 * (e[1:] + e[:-1]) for k, e in lstats.BINS.items()},
    }
    return xr.Dataset(data, coords=coords, attrs={"dimension": dimension_of(run)})


def comparison_entry(cmp: xr.Dataset) -> xr.Dataset:
    """A force comparison with a length-1 ``loading`` dim and ``comparison_`` names."""
    ds = cmp.rename({v: f"comparison_{v}" for v in cmp.data_vars})
    ds = ds.expand_dims(loading=[cmp.attrs["loading"]])
    ds["comparison_n_shared_pairs"] = ("loading", [int(cmp.attrs["n_shared_pairs"])])
    ds.attrs = {}
    return ds


def aggregate(summaries: list[xr.Dataset], comparisons: list[xr.Dataset]) -> xr.Dataset:
    """The study dataset: summaries combined by coordinates, comparisons merged in."""
    if not summaries:
        raise ValueError("aggregate: no run summaries given")
    dims = sorted({dimension_of(s) for s in summaries})
    if len(dims) > 1:
        raise ValueError(
            "aggregate: the summaries mix 2D (sigma_yy) and 3D (sigma_zz) runs; "
            "expected one dimension per study"
        )
    study = xr.combine_by_coords(summaries, combine_attrs="drop")
    if comparisons:
        entries = [comparison_entry(c) for c in comparisons]
        cmp = xr.combine_by_coords(entries, combine_attrs="drop")
        cmp = cmp.rename({"loading": "comparison_loading"})
        study = xr.merge([study, cmp], combine_attrs="drop")
    for name in study.data_vars:  # combining drops them: each variable's declared ones
        study[name].attrs = STUDY_VARS[name].attrs()
    study["rho_m"].attrs.update(long_name="matrix fraction requested (max: filled pores)")
    study["kp_over_km"].attrs.update(units="1", long_name="k_p / k_m")
    study.attrs["dimension"] = dims[0]
    return study
