#!/usr/bin/env python3
"""Case study D runs with PyPI's OMPL (2.x Python bindings): a behaviour reference.

The same runs as harness.cpp for the five families the bindings have (RRT, RRTConnect,
RRTstar, InformedRRTstar, BITstar; 50 of Table 11's 100 planners), with a Python validity
checker that counts every state check, and the same JSON-lines output with "impl":"ompl-py".
It is for behaviour (success, path length at a given number of state checks), not speed: a
Python validity checker costs about a microsecond per call, so a wall-clock budget here is not
comparable with the C++ harness; use --checks (the default) for comparisons.

What differs from harness.cpp, because of what the 2.x bindings expose:
  * Planner::params() cannot be called from Python, so parameters are set with the planners'
    setters (setRange, setRewireFactor, setSamplesPerBatch); they mean the same.
  * ProblemDefinition::setIntermediateSolutionCallback does not accept a Python function, so
    progress ([checks, best_length]) is polled from planner.bestCost() at every evaluation of
    the termination condition (once per planner iteration) for RRTstar, InformedRRTstar and
    BITstar; the other families stop at their first solution.
  * OMPL's RNG is seeded per run with the same derived seed as the C++ harness, but OMPL 2.x
    and 1.5 differ internally, so runs are not expected to be identical across the two.
"""
import argparse
import json
import math
import os
import sys
import time

import ompl.base as ob
import ompl.geometric as og
import ompl.util as ou

FAMILIES = ["RRT", "RRTConnect", "EST", "TRRT", "LBTRRT", "RRTstar", "InformedRRTstar",
            "RRTstarTunnel", "RRTstarObstacle", "BITstar"]
PY_FAMILIES = ["RRT", "RRTConnect", "RRTstar", "InformedRRTstar", "BITstar"]
RANGE_STEP = [200, 400, 600, 800, 1000, 1200, 1400, 1600, 1800, 2000]
OPT_RANGE = [2000, 200, 200, 200, 1000, 1000, 1000, 2000, 2000, 2000]
GAMMA = [1, 1, 3, 10, 1, 3, 10, 1, 3, 10]
SPB = [4000, 100, 100, 100, 1000, 1000, 1000, 8000, 8000, 8000]


def table11_params(family, config):
    c = config - 1
    if family in ("RRT", "RRTConnect"):
        return {"range": float(RANGE_STEP[c])}
    if family == "RRTstar":
        return {"range": float(OPT_RANGE[c]), "rewire_factor": float(GAMMA[c])}
    if family == "InformedRRTstar":
        return {"rewire_factor": float(c + 1)}
    if family == "BITstar":
        return {"samples_per_batch": SPB[c], "rewire_factor": float(GAMMA[c])}
    raise ValueError(f"family {family} is not in PyPI's OMPL bindings")


def rng_seed_for(seed, element_id, env_id):
    """Same derivation as harness.cpp's rngSeedFor."""
    return 1 + (seed * 100 + element_id) * 100000 + env_id


class DiscGrid:
    """Uniform grid over the bounds; a point is free iff inside the bounds and strictly outside
    every disc (|p - c| > r), the same rule as harness.cpp."""

    def __init__(self, bounds, discs, n=64):
        self.x0, self.x1, self.y0, self.y1 = bounds
        self.n = n
        self.cw = (self.x1 - self.x0) / n
        self.ch = (self.y1 - self.y0) / n
        self.cells = [[] for _ in range(n * n)]
        for (cx, cy, r) in discs:
            for iy in range(self._ix(cy - r, self.y0, self.ch), self._ix(cy + r, self.y0, self.ch) + 1):
                for ix in range(self._ix(cx - r, self.x0, self.cw), self._ix(cx + r, self.x0, self.cw) + 1):
                    ax, ay = self.x0 + ix * self.cw, self.y0 + iy * self.ch
                    nx = min(max(cx, ax), ax + self.cw)
                    ny = min(max(cy, ay), ay + self.ch)
                    if (nx - cx) ** 2 + (ny - cy) ** 2 <= r * r:
                        self.cells[iy * n + ix].append((cx, cy, r * r))
        self.discs = discs

    def _ix(self, v, lo, w):
        return min(max(int((v - lo) / w), 0), self.n - 1)

    def is_free(self, x, y):
        if x < self.x0 or x > self.x1 or y < self.y0 or y > self.y1:
            return False
        for (cx, cy, r2) in self.cells[self._ix(y, self.y0, self.ch) * self.n + self._ix(x, self.x0, self.cw)]:
            dx, dy = x - cx, y - cy
            if dx * dx + dy * dy <= r2:
                return False
        return True

    def segment_clear(self, a, b):
        vx, vy = b[0] - a[0], b[1] - a[1]
        vv = vx * vx + vy * vy
        for (cx, cy, r) in self.discs:
            t = ((cx - a[0]) * vx + (cy - a[1]) * vy) / vv if vv > 0 else 0.0
            t = min(max(t, 0.0), 1.0)
            px, py = a[0] + t * vx - cx, a[1] + t * vy - cy
            if px * px + py * py <= r * r:
                return False
        return True


class CountingChecker(ob.StateValidityChecker):
    def __init__(self, si, grid):
        super().__init__(si)
        self.grid = grid
        self.count = 0

    def isValid(self, state):
        self.count += 1
        return self.grid.is_free(state[0], state[1])


def run_once(doc, env, grid, family, config, seed, budget_kind, budget, cap):
    element_id = FAMILIES.index(family) * 10 + config - 1
    rng_seed = rng_seed_for(seed, element_id, env["env_id"])
    # Reseeding OMPL's seed generator before each run is what makes a run reproducible;
    # OMPL logs it as an error once any RNG exists, so silence only this call.
    level = ou.getLogLevel()
    ou.setLogLevel(ou.LOG_NONE)
    ou.RNG.setSeed(rng_seed)
    ou.setLogLevel(level)
    x0, x1, y0, y1 = doc["bounds"]
    space = ob.RealVectorStateSpace(2)
    b = ob.RealVectorBounds(2)
    b.setLow(0, x0)
    b.setHigh(0, x1)
    b.setLow(1, y0)
    b.setHigh(1, y1)
    space.setBounds(b)
    si = ob.SpaceInformation(space)
    checker = CountingChecker(si, grid)
    si.setStateValidityChecker(checker)
    si.setStateValidityCheckingResolution(doc["resolution"])
    si.setup()
    start, goal = space.allocState(), space.allocState()
    start[0], start[1] = doc["start"]
    goal[0], goal[1] = doc["goal"]
    pdef = ob.ProblemDefinition(si)
    pdef.setStartAndGoalStates(start, goal)
    pdef.setOptimizationObjective(ob.PathLengthOptimizationObjective(si))

    planner = getattr(og, family)(si)
    params = table11_params(family, config)
    if "range" in params:
        planner.setRange(params["range"])
    if "rewire_factor" in params:
        planner.setRewireFactor(params["rewire_factor"])
    if "samples_per_batch" in params:
        planner.setSamplesPerBatch(params["samples_per_batch"])
    planner.setProblemDefinition(pdef)
    planner.setup()
    used = {k: str(v) for k, v in params.items()}
    if hasattr(planner, "getRange"):
        used["range"] = str(planner.getRange())

    progress = []  # [checks, time, best]
    has_best = hasattr(planner, "bestCost")
    checker.count = 0
    t0 = time.perf_counter()
    capped = [False]

    def stop():
        now = time.perf_counter()
        if has_best:
            best = planner.bestCost().value()
            if math.isfinite(best) and (not progress or best < progress[-1][2]):
                progress.append((checker.count, now - t0, best))
        if budget_kind == "time":
            return now - t0 >= budget
        if checker.count >= budget:
            return True
        if now - t0 > cap:
            capped[0] = True
            return True
        return False

    status = planner.solve(ob.PlannerTerminationCondition(stop))
    elapsed = time.perf_counter() - t0
    checks = checker.count
    exact = status == ob.PlannerStatus.EXACT_SOLUTION
    out = {
        "impl": "ompl-py", "ompl_version": getattr(__import__("ompl"), "__version__", "2.x"),
        "env_id": env["env_id"], "planner": family, "config": config, "element_id": element_id,
        "seed": seed, "rng_seed": rng_seed, "budget_kind": budget_kind, "budget": budget,
        "status": status.asString(), "solved": exact, "exact": exact,
        "approximate": status == ob.PlannerStatus.APPROXIMATE_SOLUTION,
        "length": None, "path_clear": None, "checks": checks, "time_s": elapsed,
        "checks_per_s": checks / elapsed if elapsed > 0 else 0.0, "capped": capped[0],
        "first_solution_checks": None, "first_solution_time_s": None, "first_solution_length": None,
        "progress": [], "params": used,
    }
    if exact:
        path = pdef.getSolutionPath()
        length = path.length()
        pts = [(path.getState(i)[0], path.getState(i)[1]) for i in range(path.getStateCount())]
        out["length"] = length
        out["path_states"] = len(pts)
        out["path_clear"] = all(grid.segment_clear(pts[i], pts[i + 1]) for i in range(len(pts) - 1))
        if not progress or progress[-1][2] > length + 1e-9:
            progress.append((checks, elapsed, length))
        out["first_solution_checks"] = progress[0][0]
        out["first_solution_time_s"] = progress[0][1]
        out["first_solution_length"] = progress[0][2]
        out["progress"] = [[c, l] for (c, _, l) in progress]
    return out


def parse_list(s):
    out = []
    for part in s.split(","):
        if not part:
            continue
        if "-" in part[1:]:
            a, b = part.split("-", 1)
            out.extend(range(int(a), int(b) + 1))
        else:
            out.append(int(part))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--envs", required=True)
    g = ap.add_mutually_exclusive_group()
    g.add_argument("--checks", default=None, help="state-check budget(s), comma separated (default 10000)")
    g.add_argument("--time", type=float, default=None, help="wall-clock budget in seconds")
    ap.add_argument("--seeds", default="1")
    ap.add_argument("--env-ids", default=None)
    ap.add_argument("--families", default=",".join(PY_FAMILIES))
    ap.add_argument("--configs", default="1-10")
    ap.add_argument("--cap", type=float, default=30.0, help="checks mode: wall-time cap per run (s)")
    ap.add_argument("--out", default=None, help="append JSON lines here (default stdout)")
    args = ap.parse_args(argv)

    fams = [f for f in args.families.split(",") if f]
    for f in fams:
        if f not in PY_FAMILIES:
            ap.error(f"family {f} is not in PyPI's OMPL bindings (have {', '.join(PY_FAMILIES)})")
    with open(args.envs) as f:
        doc = json.load(f)
    envs = doc["envs"]
    if args.env_ids:
        want = set(parse_list(args.env_ids))
        envs = [e for e in envs if e["env_id"] in want]
    if args.time is not None:
        budgets = [("time", args.time)]
    else:
        budgets = [("checks", int(k)) for k in (args.checks or "10000").split(",") if k]
    configs = parse_list(args.configs)
    seeds = parse_list(args.seeds)

    ou.setLogLevel(ou.LOG_ERROR)
    out = open(args.out, "a") if args.out else sys.stdout
    t_start = time.perf_counter()
    n = 0
    total = len(envs) * len(fams) * len(configs) * len(seeds) * len(budgets)
    for env in envs:
        grid = DiscGrid(doc["bounds"], [tuple(d) for d in env["discs"]])
        for fam in fams:
            for cfg in configs:
                for seed in seeds:
                    for kind, budget in budgets:
                        rec = run_once(doc, env, grid, fam, cfg, seed, kind, budget, args.cap)
                        out.write(json.dumps(rec) + "\n")
                        n += 1
        out.flush()
        print(f"env {env['env_id']}: {n}/{total} runs, {time.perf_counter() - t_start:.1f} s", file=sys.stderr)
    out.flush()
    if out is not sys.stdout:
        out.close()
    sys.stdout.flush()
    sys.stderr.flush()
    # The 2.x bindings report spurious nanobind reference leaks at interpreter shutdown; all
    # output is flushed, so leave without running the interpreter's teardown.
    os._exit(0)


if __name__ == "__main__":
    main()
