#!/usr/bin/env python3
"""Write environments of case study D (paper section 8.2) as JSON for the OMPL harness.

Distribution (shared/CASE_STUDIES.md, section D):
  * bounds [0,2000]^2 (the paper's "[0,2000] x [0,20000]" is taken as a typo);
  * start (0,1000), goal (2000,1000);
  * one disc radius per environment, uniform in [10,150];
  * disc count ~ Poisson(intensity 1e-5 per unit area * 4e6) = Poisson(40);
  * centres uniform in the bounds;
  * plus a disc of radius 7 at (1000,1000), always last in the list.

Start and goal must be free. A state is in collision when it is inside or on a disc
(|p - c| <= r), so a random disc with |start - c| <= r or |goal - c| <= r has its centre
resampled (uniformly, same radius) until it covers neither; the count is unchanged. How many
discs were resampled is recorded per environment ("resampled").

Output format (read by harness.cpp, python_ompl.py and, later, lp's bench):
  {"bounds":[0,2000,0,2000],"start":[0,1000],"goal":[2000,1000],"resolution":0.001,
   "seed":..., "envs":[{"env_id":0,"radius":r,"resampled":k,"discs":[[x,y,r],...]},...]}
"resolution" is the motion-validation resolution as a fraction of the space's maximum extent
(OMPL's SpaceInformation::setStateValidityCheckingResolution): 0.001 * 2828.4 = 2.83 units.
OMPL's default 0.01 (28.3 units) would step over the radius-7 disc at the centre.
Only the standard library and numpy are used; the same seed gives the same file.
"""
import argparse
import json
import math
import sys

import numpy as np

LO, HI = 0.0, 2000.0
START = (0.0, 1000.0)
GOAL = (2000.0, 1000.0)
INTENSITY = 1e-5
CENTRE_DISC = (1000.0, 1000.0, 7.0)


def covers(cx, cy, r, p):
    return math.hypot(cx - p[0], cy - p[1]) <= r


def gen_env(rng, env_id):
    radius = float(rng.uniform(10.0, 150.0))
    area = (HI - LO) ** 2
    n = int(rng.poisson(INTENSITY * area))
    discs = []
    resampled = 0
    for _ in range(n):
        while True:
            cx, cy = (float(v) for v in rng.uniform(LO, HI, size=2))
            if not covers(cx, cy, radius, START) and not covers(cx, cy, radius, GOAL):
                break
            resampled += 1
        discs.append([round(cx, 6), round(cy, 6), round(radius, 6)])
    discs.append(list(CENTRE_DISC))
    return {"env_id": env_id, "radius": round(radius, 6), "resampled": resampled, "discs": discs}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-n", "--num-envs", type=int, default=50)
    ap.add_argument("--seed", type=int, default=20240605)
    ap.add_argument("--resolution", type=float, default=0.001)
    ap.add_argument("-o", "--out", default="-", help="output path, '-' for stdout")
    args = ap.parse_args(argv)
    if args.num_envs < 1:
        ap.error("--num-envs must be >= 1")
    rng = np.random.default_rng(args.seed)
    doc = {
        "bounds": [LO, HI, LO, HI],
        "start": list(START),
        "goal": list(GOAL),
        "resolution": args.resolution,
        "seed": args.seed,
        "envs": [gen_env(rng, i) for i in range(args.num_envs)],
    }
    text = json.dumps(doc, separators=(",", ":")) + "\n"
    if args.out == "-":
        sys.stdout.write(text)
    else:
        with open(args.out, "w") as f:
            f.write(text)
        counts = [len(e["discs"]) - 1 for e in doc["envs"]]
        print(f"wrote {args.num_envs} envs to {args.out}: discs per env mean "
              f"{np.mean(counts):.1f} (min {min(counts)}, max {max(counts)}), "
              f"{sum(e['resampled'] for e in doc['envs'])} discs resampled off start/goal",
              file=sys.stderr)


if __name__ == "__main__":
    main()
