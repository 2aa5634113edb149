#!/usr/bin/env python3
"""Compare case-D planner runs: OMPL C++ (harness.cpp), OMPL Python (python_ompl.py), lp.

Reads one or more JSON-lines files in the shared run format (one run per line, fields impl,
env_id, planner, config, seed, budget_kind, budget, solved, length, checks, time_s,
first_solution_checks, first_solution_time_s, progress) and prints Markdown:

  1. per budget (kind and value) and family, one row per implementation: runs, success rate,
     median and mean path length of solved runs, median checks and time to first solution,
     state checks per second, and runs that overran a time budget by more than 50%;
  2. the calibration for time budgets: state checks done within the budget, per family and
     overall (median and quartiles over envs, configs and seeds), over the runs that used the
     whole budget and over all runs;
  3. for the optimising families, success and median best length at 1k, 5k, 10k, 50k checks
     (from each run's progress; a run counts at T only if it did at least T checks or was
     stopped by a check budget of at least T);
  4. environment by environment, for each family, the fraction of runs each implementation
     solved at a shared budget, with a summary of where they disagree;
  5. with OMPL C++ among the files, each other implementation against it at each state-check
     budget: the difference in the share of runs with a first solution within T checks, and in
     the median checks to a first solution of the solved runs, with 95% percentile intervals
     from resampling environments (`--bootstrap` resamples, fixed seed), since runs on one
     environment are not independent.

Works with any subset of implementations (only the OMPL files before lp's exist). Standard
library only.
"""
import argparse
import collections
import json
import math
import random
import statistics
import sys

FAMILIES = ["RRT", "RRTConnect", "EST", "TRRT", "LBTRRT", "RRTstar", "InformedRRTstar",
            "RRTstarTunnel", "RRTstarObstacle", "BITstar"]
OPTIMISING = ["LBTRRT", "RRTstar", "InformedRRTstar", "RRTstarTunnel", "RRTstarObstacle", "BITstar"]
IMPL_ORDER = ["ompl-cpp", "ompl-py", "lp"]
THRESHOLDS = [1000, 5000, 10000, 50000]


def fam_key(f):
    return (FAMILIES.index(f) if f in FAMILIES else len(FAMILIES), f)


def impl_key(i):
    return (IMPL_ORDER.index(i) if i in IMPL_ORDER else len(IMPL_ORDER), i)


def load(paths):
    runs = []
    for p in paths:
        with open(p) as f:
            for n, line in enumerate(f, 1):
                line = line.strip()
                if not line:
                    continue
                try:
                    r = json.loads(line)
                except json.JSONDecodeError as e:
                    sys.exit(f"{p}:{n}: not JSON: {e}")
                for k in ("impl", "env_id", "planner", "budget_kind", "budget", "solved", "checks"):
                    if k not in r:
                        sys.exit(f"{p}:{n}: missing field {k!r}")
                # runs of a variant (T-RRT without an objective) are kept apart from the default
                obj = (r.get("params") or {}).get("objective")
                if r["planner"] == "TRRT" and obj == "mechanical":
                    r["planner"] = "TRRT[mechanical]"
                runs.append(r)
    return runs


def q(xs, p):
    """Quantile with linear interpolation (xs non-empty)."""
    xs = sorted(xs)
    if len(xs) == 1:
        return xs[0]
    h = (len(xs) - 1) * p
    lo = math.floor(h)
    hi = min(lo + 1, len(xs) - 1)
    return xs[lo] + (h - lo) * (xs[hi] - xs[lo])


def fmt(x, nd=1):
    if x is None:
        return "-"
    if isinstance(x, float) and (math.isnan(x) or math.isinf(x)):
        return "-"
    if isinstance(x, int):
        return f"{x:,}"
    if abs(x) >= 1e5:
        return f"{x:,.0f}"
    return f"{x:,.{nd}f}"


def fmt_si(x):
    if x is None:
        return "-"
    for div, suf in ((1e9, "G"), (1e6, "M"), (1e3, "k")):
        if abs(x) >= div:
            return f"{x / div:.2f}{suf}"
    return f"{x:.0f}"


def budget_label(kind, budget):
    return f"{budget:g} s wall clock" if kind == "time" else f"{int(budget):,} state checks"


def table(header, rows):
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(out)


def summary_tables(runs):
    out = []
    groups = collections.defaultdict(list)
    for r in runs:
        groups[(r["budget_kind"], float(r["budget"]))].append(r)
    for (kind, budget) in sorted(groups, key=lambda k: (k[0] != "time", k[1])):
        g = groups[(kind, budget)]
        out.append(f"### Budget: {budget_label(kind, budget)}\n")
        header = ["family", "impl", "runs", "success", "median length", "mean length",
                  "median first-sol checks", "median first-sol time (ms)", "checks/s", "overran 1.5x"]
        rows = []
        by = collections.defaultdict(list)
        for r in g:
            by[(r["planner"], r["impl"])].append(r)
        for (fam, impl) in sorted(by, key=lambda k: (fam_key(k[0]), impl_key(k[1]))):
            rs = by[(fam, impl)]
            sol = [r for r in rs if r["solved"]]
            lens = [r["length"] for r in sol if r.get("length") is not None]
            fsc = [r["first_solution_checks"] for r in sol if r.get("first_solution_checks") is not None]
            fst = [r["first_solution_time_s"] for r in sol if r.get("first_solution_time_s") is not None]
            tot_t = sum(r.get("time_s") or 0 for r in rs)
            tot_c = sum(r["checks"] for r in rs)
            over = sum(1 for r in rs if kind == "time" and (r.get("time_s") or 0) > 1.5 * budget)
            rows.append([fam, impl, len(rs), f"{100 * len(sol) / len(rs):.1f}%",
                         fmt(statistics.median(lens)) if lens else "-",
                         fmt(statistics.mean(lens)) if lens else "-",
                         fmt(statistics.median(fsc), 0) if fsc else "-",
                         fmt(1e3 * statistics.median(fst), 3) if fst else "-",
                         fmt_si(tot_c / tot_t) if tot_t > 0 else "-",
                         over if kind == "time" else "-"])
        out.append(table(header, rows))
        out.append("")
    return "\n".join(out)


def calibration(runs):
    out = []
    groups = collections.defaultdict(list)
    for r in runs:
        if r["budget_kind"] == "time":
            groups[(r["impl"], float(r["budget"]))].append(r)
    if not groups:
        return ""
    for (impl, budget) in sorted(groups, key=lambda k: (impl_key(k[0]), k[1])):
        g = groups[(impl, budget)]
        out.append(f"### Calibration ({impl}): state checks done within {budget:g} s\n")
        out.append(
            "`full` = runs that used the whole budget (time_s >= 95% of it: the optimising planners, "
            "and runs that did not solve); the others stopped at their first solution. `wall` = checks "
            "done before the wall-clock deadline. `cpu-normalised` = checks x budget / min(cpu_s, "
            "budget), what the run would have done with the CPU to itself for the whole budget (runs "
            "without cpu_s use wall time). `clean` = full runs whose thread had at least 97% of the "
            "wall time on a CPU. `early runs: rate x budget` = cpu-normalised throughput of the runs "
            "that stopped at a solution.\n")
        header = ["family", "full runs", "wall Q1", "wall median", "wall Q3", "clean runs", "clean median",
                  "cpu-norm Q1", "cpu-norm median", "cpu-norm Q3", "early runs", "early: rate x budget median"]
        rows = []
        fams = sorted({r["planner"] for r in g}, key=fam_key)

        def norm(r):
            cpu = r.get("cpu_s") or r.get("time_s") or 0
            return r["checks"] * budget / min(cpu, budget) if cpu > 0 else None

        for fam in fams + ["all families"]:
            rs = g if fam == "all families" else [r for r in g if r["planner"] == fam]
            full = [r for r in rs if (r.get("time_s") or 0) >= 0.95 * budget]
            early = [r for r in rs if (r.get("time_s") or 0) < 0.95 * budget]
            wall = [r["checks"] for r in full]
            clean = [r["checks"] for r in full
                     if r.get("cpu_s") is not None and r["cpu_s"] >= 0.97 * min(r["time_s"], budget)]
            cn = [x for x in (norm(r) for r in full) if x is not None]
            er = [x for x in (norm(r) for r in early) if x is not None]
            rows.append([fam, len(full),
                         fmt_si(q(wall, 0.25)) if wall else "-", fmt_si(q(wall, 0.5)) if wall else "-",
                         fmt_si(q(wall, 0.75)) if wall else "-",
                         len(clean), fmt_si(q(clean, 0.5)) if clean else "-",
                         fmt_si(q(cn, 0.25)) if cn else "-", fmt_si(q(cn, 0.5)) if cn else "-",
                         fmt_si(q(cn, 0.75)) if cn else "-",
                         len(early), fmt_si(q(er, 0.5)) if er else "-"])
        out.append(table(header, rows))
        out.append("")
    return "\n".join(out)


def best_at(r, T):
    """Best length with at most T checks, None if unsolved by then; raises LookupError if the
    run did not cover T checks."""
    covered = r["checks"] >= T or (r["budget_kind"] == "checks" and float(r["budget"]) >= T) or (
        r["solved"] and r["planner"] not in OPTIMISING)
    if not covered:
        raise LookupError
    best = None
    for c, l in r.get("progress") or []:
        if c <= T and (best is None or l < best):
            best = l
    return best


def anytime_tables(runs):
    out = []
    groups = collections.defaultdict(list)
    for r in runs:
        if r["planner"] in OPTIMISING:
            groups[(r["budget_kind"], float(r["budget"]))].append(r)
    for (kind, budget) in sorted(groups, key=lambda k: (k[0] != "time", k[1])):
        g = groups[(kind, budget)]
        out.append(f"### Best length against state checks (runs with budget {budget_label(kind, budget)})\n")
        out.append("Each cell: success at T checks / median best length of the runs solved by T "
                   "(n = runs that covered T).\n")
        header = ["family", "impl"] + [f"{T // 1000}k checks" for T in THRESHOLDS]
        rows = []
        by = collections.defaultdict(list)
        for r in g:
            by[(r["planner"], r["impl"])].append(r)
        for (fam, impl) in sorted(by, key=lambda k: (fam_key(k[0]), impl_key(k[1]))):
            cells = []
            for T in THRESHOLDS:
                vals = []
                for r in by[(fam, impl)]:
                    try:
                        vals.append(best_at(r, T))
                    except LookupError:
                        pass
                if not vals:
                    cells.append("-")
                    continue
                sol = [v for v in vals if v is not None]
                med = fmt(statistics.median(sol)) if sol else "-"
                cells.append(f"{100 * len(sol) / len(vals):.0f}% / {med} (n={len(vals)})")
            rows.append([fam, impl] + cells)
        out.append(table(header, rows))
        out.append("")
    return "\n".join(out)


def per_env_tables(runs, full):
    out = []
    groups = collections.defaultdict(list)
    for r in runs:
        groups[(r["budget_kind"], float(r["budget"]))].append(r)
    for (kind, budget) in sorted(groups, key=lambda k: (k[0] != "time", k[1])):
        g = groups[(kind, budget)]
        impls = sorted({r["impl"] for r in g}, key=impl_key)
        frac = collections.defaultdict(lambda: [0, 0])
        for r in g:
            c = frac[(r["planner"], r["env_id"], r["impl"])]
            c[0] += bool(r["solved"])
            c[1] += 1
        fams = sorted({r["planner"] for r in g}, key=fam_key)
        envs = sorted({r["env_id"] for r in g})
        out.append(f"### Environment by environment: fraction of runs solved ({budget_label(kind, budget)})\n")
        # compact: one row per family, per implementation the number of envs in which it solved
        # all / some / none of its runs, and (with two or more implementations) the envs where
        # one solved >= half of its runs and another solved none.
        header = ["family"] + [f"{i}: all/some/none" for i in impls]
        if len(impls) > 1:
            header.append("envs where one solved >=50% and another 0%")
        rows = []
        for fam in fams:
            row = [fam]
            for i in impls:
                if not any(frac[(fam, e, i)][1] for e in envs):
                    row.append("-")
                    continue
                a = s = n = 0
                for e in envs:
                    k, t = frac[(fam, e, i)]
                    if t == 0:
                        continue
                    if k == t:
                        a += 1
                    elif k > 0:
                        s += 1
                    else:
                        n += 1
                row.append(f"{a}/{s}/{n}")
            if len(impls) > 1:
                dis = []
                for e in envs:
                    fr = {i: frac[(fam, e, i)][0] / frac[(fam, e, i)][1] for i in impls if frac[(fam, e, i)][1]}
                    if len(fr) > 1 and max(fr.values()) >= 0.5 and min(fr.values()) == 0:
                        dis.append(str(e))
                row.append(", ".join(dis) if dis else "none")
            rows.append(row)
        out.append(table(header, rows))
        out.append("")
        if full:
            header = ["env"] + [f"{fam} {i}" if len(impls) > 1 else fam for fam in fams for i in impls]
            rows = []
            for e in envs:
                row = [e]
                for fam in fams:
                    for i in impls:
                        k, t = frac[(fam, e, i)]
                        row.append(f"{k}/{t}" if t else "-")
                rows.append(row)
            out.append(table(header, rows))
            out.append("")
    return "\n".join(out)


def first_checks(r):
    """Checks to the first solution, infinite for an unsolved run."""
    x = r.get("first_solution_checks")
    return x if r["solved"] and x is not None else math.inf


def difference_tables(runs, resamples, ref="ompl-cpp"):
    """Each implementation against `ref` at the state-check budgets both ran, per family, with
    environment-bootstrap intervals (see the module doc, item 5). Only the runs both
    implementations made are compared: the same environment, configuration and seed."""
    if ref not in {r["impl"] for r in runs} or resamples < 1:
        return ""
    # (budget, family, impl) -> (env, config, seed) -> checks to the first solution.
    groups = collections.defaultdict(dict)
    for r in runs:
        if r["budget_kind"] == "checks":
            key = (int(float(r["budget"])), r["planner"], r["impl"])
            groups[key][(r["env_id"], r.get("config"), r.get("seed"))] = first_checks(r)
    out = []
    for budget in sorted({k[0] for k in groups}):
        thresholds = [T for T in THRESHOLDS if T < budget] + [budget]
        header = (["family", "impl", "shared runs (envs)"]
                  + [f"within {T:,} checks" for T in thresholds]
                  + ["median first-solution checks"])
        rows = []
        for fam in sorted({k[1] for k in groups if k[0] == budget}, key=fam_key):
            a = groups.get((budget, fam, ref))
            if not a:
                continue
            for impl in sorted({k[2] for k in groups if k[:2] == (budget, fam)} - {ref},
                               key=impl_key):
                b = groups[(budget, fam, impl)]
                shared = sorted(set(a) & set(b), key=str)
                if not shared:
                    continue
                by_env = collections.defaultdict(list)
                for run in shared:
                    by_env[run[0]].append(run)
                envs = sorted(by_env, key=str)

                # Per environment: runs, solved within each T, and the solved runs' checks.
                def per_env(g):
                    out = {}
                    for e in envs:
                        xs = [g[run] for run in by_env[e]]
                        out[e] = (len(xs), [sum(1 for x in xs if x <= T) for T in thresholds],
                                  [x for x in xs if x < math.inf])
                    return out
                pa, pb = per_env(a), per_env(b)

                def stats(p, sample):
                    n = sum(p[e][0] for e in sample)
                    within = [sum(p[e][1][i] for e in sample) / n for i in range(len(thresholds))]
                    solved = [x for e in sample for x in p[e][2]]
                    return within, (statistics.median(solved) if solved else math.nan)

                (wa, ma), (wb, mb) = stats(pa, envs), stats(pb, envs)
                # Seeded per comparison, so that other files do not move its intervals.
                rng = random.Random(f"{budget}/{fam}/{impl}/{ref}")
                boots = []
                for _ in range(resamples):
                    sample = [rng.choice(envs) for _ in envs]
                    (xa, ya), (xb, yb) = stats(pa, sample), stats(pb, sample)
                    boots.append([u - v for u, v in zip(xb, xa)] + [yb - ya])

                cells = [f"{len(shared):,} ({len(envs)})"]
                for i, (u, v) in enumerate(zip(wb, wa)):
                    col = sorted(x[i] for x in boots)
                    cells.append(f"{100 * u:.1f}% vs {100 * v:.1f}%: {100 * (u - v):+.1f} "
                                 f"[{100 * q(col, 0.025):+.1f}, {100 * q(col, 0.975):+.1f}]")
                if math.isnan(ma) or math.isnan(mb):
                    cells.append(f"{fmt(mb, 0)} vs {fmt(ma, 0)}")
                else:
                    # Over the resamples where both solved something.
                    col = sorted(v[-1] for v in boots if not math.isnan(v[-1]))
                    cells.append(f"{fmt(mb, 0)} vs {fmt(ma, 0)}: {mb - ma:+,.0f} "
                                 f"[{q(col, 0.025):+,.0f}, {q(col, 0.975):+,.0f}]")
                rows.append([fam, f"{impl} vs {ref}"] + cells)
        if rows:
            out.append(f"### Budget: {budget_label('checks', budget)}\n")
            out.append(f"Each cell: {{impl}} vs {ref} on the runs both made (same environment, "
                       f"configuration and seed), the difference, and its 95% interval over "
                       f"{resamples:,} resamples of the environments (points for the shares). "
                       f"With few shared environments the intervals mean little.\n")
            out.append(table(header, rows))
            out.append("")
    return "\n".join(out)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("files", nargs="+", help="results JSONL files")
    ap.add_argument("--per-env", action="store_true",
                    help="also print the full env x family table of solved fractions")
    ap.add_argument("--bootstrap", type=int, default=1000, metavar="N",
                    help="environment resamples for the intervals against OMPL C++ (0: none)")
    args = ap.parse_args(argv)
    runs = load(args.files)
    if not runs:
        sys.exit("no runs in " + ", ".join(args.files))
    impls = sorted({r["impl"] for r in runs}, key=impl_key)
    print(f"## Case D planner runs: {len(runs):,} runs from {', '.join(impls)}\n")
    print(f"Environments: {len({r['env_id'] for r in runs})}; seeds: "
          f"{sorted({r.get('seed') for r in runs})}\n")
    print("## Summary per family\n")
    print(summary_tables(runs))
    cal = calibration(runs)
    if cal:
        print("## Calibration\n")
        print(cal)
    print("## Optimising planners: best length against state checks\n")
    print(anytime_tables(runs))
    print("## Environment by environment\n")
    print(per_env_tables(runs, args.per_env))
    diff = difference_tables(runs, args.bootstrap)
    if diff:
        print("## Against OMPL C++, with environment-bootstrap intervals\n")
        print(diff)


if __name__ == "__main__":
    main()
