"""Fracture criteria and stopping rules under refinement: which strength is objective.

Run by hand; it prints Markdown tables that docs/model.md ("Objective fracture") quotes.
Not a speed benchmark: a measurement of the physics too slow for the tests and, with the
held-strain rule in compression (thousands of events a run), for the pipeline's grid::

    MKL_NUM_THREADS=1 python benchmarks/fracture_criteria.py --jobs 2 \\
        --nd 10 14 20 --seeds 1 2 3 --out /tmp/criteria.json

(``--criteria sawtooth`` for the saw-tooth law alone: 52 min of CPU at 10 / 14 / 20 here, 26
min wall with two jobs; ``--criteria sawtooth --loadings compression --softening next_break
--nd 20 28``: 31 min wall with two jobs; the ductility ladder, ``--criteria sawtooth
--crack-openings 1.5e-4 4.2e-4 6e-4 --nd 20 --softening next_break``: 24 runs, 100 min
wall with two jobs beside a third run, and ``--criteria --crack-openings 2.143e-4 --nd 28
--softening next_break``, 6 runs, 91 min wall in one job.)

``--crack-openings`` adds the saw-tooth law at each of those crack openings (criteria named
``sawtooth w=...``), the ladder at a fixed spacing that tells a dependence on w_c from one on
the spacing; ``--crack-strains`` the law at each of those crack strains w_c / a (``sawtooth
e=...``: a fixed ductility, the pipeline's law); ``--teeth`` the number of teeth of both (a
criterion per value, ``... n=N``); an empty ``--criteria`` runs those alone. ``--n-particles``
changes the samples' size. Each run's line is printed as it ends. The fixed-ductility ladder
(docs/model.md, "The pipeline's law: a fixed ductility"): ``--criteria --crack-strains 6e-3
--nd 10 14 --softening next_break``, 12 runs, 717 s wall with two jobs; the teeth:
``--criteria --crack-strains 6e-3 --teeth 10 20 --nd 10 --softening next_break``, 698 s;
the sample size: ``--n-particles 400 --nd 10 --loadings tension --criteria local
--crack-openings 3e-4 1.2e-3 --softening next_break``, 1431 s. Where the teeth lie
(docs/model.md, "Where the teeth lie"): ``--criteria --crack-strains 6e-3 --teeth 5 10 20
--tooth-spacings uniform geometric --nd 10 --softening next_break``, 36 runs, 2645 s wall
with two jobs, and ``--criteria --crack-strains 6e-3 --tooth-spacings geometric --nd 14
--softening next_break``, 6 runs, 814 s in one job.

The samples are the convergence study's fracture samples (``config/config.yaml``): 100-disk
packings, ρ^m = 0.12, k_p = 25 k_m, contact zones of 0.05 d̄ (``--contact-gap``; 0 is the
paper's matrix), ``tension_pm`` 5e-4, the
other thresholds at their defaults, to 30 % of the peak. For each resolution, seed and
loading it runs the local criterion, the critical distance ℓ = 0.2 d̄ averaged over the
intact bonds or over all bonds (``FractureParams.average_over``), and the saw-tooth law
with the local criterion (``FractureParams.teeth``, ``crack_opening``), each under the two
stopping rules (``FractureParams.softening``). Both rules follow the same events (only the
end of the log differs), so each criterion runs once with ``held_strain`` and the
``next_break`` run is read off as the prefix before its first stop; ``--softening
next_break`` runs that rule alone, the cheaper run at fine spacings (it records no
``held_strain`` figures).

Per run it records the strength (the peak of the log), the strain at the peak, the events
to the peak and in all, and the secant modulus (stress after the break over its strain,
over the intact modulus) at the peak and where the ``next_break`` rule would have stopped.
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import platform
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from lemsim.fracture import fracture
from lemsim.lattice import LatticeParams, build_lattice
from lemsim.linear import SolverError
from lemsim.packing import make_packing
from lemsim.params import FractureParams, PackingParams, SolveParams

#: FractureParams of each criterion: local, the critical distance over the intact bonds or
#: over all, and the saw-tooth law (5 teeth, crack opening 3e-4 d̄) with the local criterion.
CRITERIA = {
    "local": {"critical_distance": 0.0},
    "intact": {"critical_distance": 0.2},
    "all": {"critical_distance": 0.2, "average_over": "all"},
    "sawtooth": {"teeth": 5, "crack_opening": 3e-4},
}
STOP = 0.3


def next_break_end(stress: np.ndarray, stop: float) -> int:
    """Events a ``next_break`` run keeps: up to the first whose stress is below ``stop``
    of the peak so far (that event is not made)."""
    peak = np.maximum.accumulate(np.abs(stress))
    below = np.flatnonzero(np.abs(stress) < stop * peak)
    return int(below[0]) if below.size else stress.size


def one(task: tuple[int, int, str, str, int, str, dict, int, float]) -> dict:
    seed, nd, loading, criterion, max_events, softening, model, n_particles, gap = task
    packing = make_packing(PackingParams(n_particles=n_particles, seed=seed))
    grid = LatticeParams(nodes_per_diameter=nd, rho_m=0.12, contact_gap=gap)
    lat = build_lattice(packing.x, packing.radius, packing.box, grid)
    fp = FractureParams(tension_pm=5e-4, stop_fraction=STOP, softening=softening,
                        max_events=max_events, **model)  # fmt: skip
    params = SolveParams(loading=loading, kp_over_km=25.0)
    start = time.perf_counter()
    try:
        r = fracture(lat, params, fp, name=f"s{seed} nd{nd}")
    except SolverError as exc:  # kept in the table's count, not averaged
        return {"seed": seed, "nd": nd, "loading": loading, "criterion": criterion,
                "error": str(exc)}  # fmt: skip
    wall = time.perf_counter() - start
    secant = r.stress_after / r.strain / r.effective_modulus
    out = {"seed": seed, "nd": nd, "loading": loading, "criterion": criterion,
           "status": r.status, "wall_s": wall}  # fmt: skip
    n = next_break_end(r.stress, STOP)
    # The held-strain rule can end a log before the next-break rule would (the stress at
    # the held strain is below the fraction, the next break's above): then the next-break
    # figures are of a log cut short, and say so.
    out["next_break_cut_short"] = bool(n == r.stress.size and r.status == "softened"
                                       and softening == "held_strain")  # fmt: skip
    rules = {"next_break": n}
    if softening == "held_strain":
        rules["held_strain"] = r.stress.size
    for rule, stop in rules.items():
        s = np.abs(r.stress[:stop])
        peak = int(np.argmax(s))
        out[rule] = {"strength": float(s[peak]), "strain": float(abs(r.strain[peak])),
                     "peak_event": peak, "events": int(stop),
                     "secant_at_peak": float(secant[peak]),
                     "secant_at_end": float(secant[stop - 1])}  # fmt: skip
    return out


def table(rows: list[dict], rule: str, loading: str, nds: list[int]) -> str:
    lines = [f"{rule}, {loading}: strength (1e-4 k_m/d̄, seed mean ± std) at "
             + " / ".join(map(str, nds)) + " nodes per diameter, change per step; "
             "events to the peak; secant at the end",
             "",
             "| criterion | strength | change per step | events to the peak | secant at the end |",
             "|---|---|---|---|---|"]  # fmt: skip
    for criterion in dict.fromkeys(r["criterion"] for r in rows):
        got = [[r[rule] for r in rows if r["criterion"] == criterion and r["nd"] == nd
                and r["loading"] == loading and rule in r] for nd in nds]  # fmt: skip
        if not any(got):
            continue
        # A resolution a criterion was not run at is a dash; steps join the runs on each side.
        mean = [np.mean([g["strength"] for g in x]) * 1e4 if x else np.nan for x in got]
        std = [np.std([g["strength"] for g in x]) * 1e4 if x else np.nan for x in got]
        steps = [f"{100 * (b / a - 1):+.1f} %" for a, b in zip(mean, mean[1:], strict=False)
                 if np.isfinite(a) and np.isfinite(b)]  # fmt: skip
        events = [f"{np.mean([g['peak_event'] for g in x]):.0f}" if x else "—" for x in got]
        secant = [f"{np.mean([g['secant_at_end'] for g in x]):.2f}" if x else "—" for x in got]
        lines.append(f"| {criterion} | " + " / ".join(
                     f"{m:.2f} ± {s:.2f}" if np.isfinite(m) else "—" for m, s in
                     zip(mean, std, strict=True)) + f" | {', '.join(steps)} | "
                     + " / ".join(events) + " | " + " / ".join(secant) + " |")  # fmt: skip
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--nd", type=int, nargs="+", default=[10, 14, 20])
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--loadings", nargs="+", default=["tension", "compression"])
    ap.add_argument("--criteria", nargs="*", default=list(CRITERIA), choices=list(CRITERIA))
    ap.add_argument(
        "--crack-openings",
        type=float,
        nargs="+",
        default=[],
        help="also the saw-tooth law with each of these crack openings (d̄): criteria "
        "'sawtooth w=...' (the ductility ladder at a fixed spacing)",
    )
    ap.add_argument(
        "--crack-strains",
        type=float,
        nargs="+",
        default=[],
        help="also the saw-tooth law with each of these crack strains (w_c / a): criteria "
        "'sawtooth e=...' (a fixed ductility at every spacing)",
    )
    ap.add_argument(
        "--teeth",
        type=int,
        nargs="+",
        default=[5],
        help="teeth of the --crack-openings and --crack-strains laws, each a criterion "
        "(named '... n=N' unless only the default 5)",
    )
    ap.add_argument(
        "--tooth-spacings",
        nargs="+",
        default=["uniform"],
        choices=list(FractureParams.CHOICES["tooth_spacing"]),
        help="where the teeth of the --crack-openings and --crack-strains laws lie, each a "
        "criterion (named '... geometric' for geometric teeth)",
    )
    ap.add_argument("--n-particles", type=int, default=100, help="disks in each packing")
    ap.add_argument(
        "--contact-gap",
        type=float,
        default=0.05,
        help="lattice.contact_gap of the samples (0: the paper's matrix)",
    )
    ap.add_argument("--max-events", type=int, default=100_000)
    ap.add_argument(
        "--softening",
        default="held_strain",
        choices=["held_strain", "next_break"],
        help="the runs' stopping rule (held_strain also reads next_break off)",
    )
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--out", help="JSON file of every run (read back with --table-only)")
    ap.add_argument("--table-only", action="store_true", help="tables from --out, no runs")
    args = ap.parse_args()
    if args.table_only:
        with open(args.out) as f:
            rows = json.load(f)
    else:
        models = {c: CRITERIA[c] for c in args.criteria}
        for n, where in itertools.product(args.teeth, args.tooth_spacings):
            tag = ("" if args.teeth == [5] else f" n={n}") + (
                "" if where == "uniform" else f" {where}")  # fmt: skip
            law = {"teeth": n, "tooth_spacing": where}
            for w in args.crack_openings:
                models[f"sawtooth w={w:g}{tag}"] = {**law, "crack_opening": w}
            for e in args.crack_strains:
                models[f"sawtooth e={e:g}{tag}"] = {**law, "crack_strain": e}
        tasks = [(s, nd, ld, c, args.max_events, args.softening, m, args.n_particles,
                  args.contact_gap)
                 for nd in args.nd for ld in args.loadings
                 for c, m in models.items() for s in args.seeds]  # fmt: skip
        start = time.perf_counter()
        with ProcessPoolExecutor(args.jobs) as pool:
            rows = []
            for row in pool.map(one, tasks):  # in task order, each as it comes
                rows.append(row)
                got = row.get(args.softening, {}).get("strength", float("nan"))
                print(f"[{len(rows)}/{len(tasks)}] {row['criterion']} {row['loading']} seed "
                      f"{row['seed']} nd {row['nd']}: strength {got:.4g}", flush=True)  # fmt: skip
        print(f"{len(rows)} runs in {time.perf_counter() - start:.0f} s, {args.jobs} jobs, "
              f"{platform.node()}, {time.strftime('%Y-%m-%d')}, "
              f"MKL_NUM_THREADS={os.environ.get('MKL_NUM_THREADS')}")  # fmt: skip
        if args.out:
            with open(args.out, "w") as f:
                json.dump(rows, f, indent=1)
    nds = sorted({r["nd"] for r in rows})
    for r in rows:
        if "error" in r:
            print(f"failed: {r['criterion']} {r['loading']} seed {r['seed']} nd {r['nd']}: "
                  f"{r['error']}")  # fmt: skip
    for rule in [r for r in ("next_break", "held_strain") if any(r in row for row in rows)]:
        for loading in args.loadings:
            print("\n" + table(rows, rule, loading, nds) + "\n")


if __name__ == "__main__":
    main()
