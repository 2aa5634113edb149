"""Independent optima of lp's level objective (src/learn/solvers.rs), for the solver tests.

    J(beta) = sum_ij l_ij psi(s_ij) + lambda/2 ||beta||^2,  psi = hinge (1 + s)_+ or square (1 + s)^2

phi(x) ("env"): s_ij = x_i . (beta_j - mean_k beta_k), x_i the standardised features with a
trailing 1; phi(x, xi) ("pair"): s_ij = x_ij . beta on the centred pair features.

Two ways, both independent of lp's code:

- `cvxpy PROBLEM.json`: the primal in cvxpy, solved by Clarabel at tight tolerances (small
  problems: it builds the dense product explicitly). PROBLEM.json has "kind", "l", "x" (design
  rows), "losses" (rows x l, row-major), "lambdas", "surrogates". Prints one line per
  (surrogate, lambda): `surrogate lambda objective status`.
- `ipm COSTS,FEATURES,SPLIT LAMBDA...`: a case-C-sized phi(x) hinge problem read from lp's
  artifact folders (level 1, the training split), solved by a primal-dual interior-point
  method written here in numpy/scipy (LAPACK Cholesky per element, the centring by an r x r
  Schur complement) to a relative duality gap of 1e-9, with its certificate recomputed from
  the final dual point. Prints `hinge lambda objective dual gap iterations seconds` per lambda.
  Minutes per lambda at case C's size: a documented command, not a test (see README).
"""
import json
import sys
import time

import numpy as np


def objective(kind, x, losses, l, beta, sur, lam):
    if kind == "env":
        b = beta.reshape(l, -1)
        s = x @ (b - b.mean(0)).T
    else:
        s = (x @ beta).reshape(-1, l)
    u = 1 + s
    psi = np.maximum(u, 0) if sur == "hinge" else u * u
    return float((losses * psi).sum() + lam / 2 * (beta * beta).sum())


def run_cvxpy(path):
    import cvxpy as cp

    p = json.load(open(path))
    kind, l = p["kind"], p["l"]
    x = np.array(p["x"], dtype=float)
    dp = x.shape[1]
    losses = np.array(p["losses"], dtype=float).reshape(-1, l)
    for sur in p["surrogates"]:
        for lam in p["lambdas"]:
            if kind == "env":
                b = cp.Variable((l, dp))
                s = x @ (b - cp.sum(b, axis=0, keepdims=True) / l).T
            else:
                b = cp.Variable(dp)
                s = cp.reshape(x @ b, (losses.shape[0], l), order="C")
            psi = cp.pos(1 + s) if sur == "hinge" else cp.square(1 + s)
            prob = cp.Problem(cp.Minimize(cp.sum(cp.multiply(losses, psi)) + lam / 2 * cp.sum_squares(b)))
            prob.solve(solver=cp.CLARABEL, tol_gap_rel=1e-10, tol_gap_abs=1e-10, tol_feas=1e-10,
                       max_iter=500)
            beta = np.asarray(b.value, dtype=float).ravel()
            j = objective(kind, x, losses, l, beta, sur, lam)
            print(f"{sur} {lam!r} {j!r} {prob.status}", flush=True)


def load_level1(spec):
    import pyarrow.parquet as pq

    dirs = spec.split(",")
    sp = pq.read_table(dirs[2] + "/data.parquet").to_pydict()
    env, split = np.array(sp["env_id"]), np.array(sp["split"])
    idx = {e: i for i, e in enumerate(env)}
    c = pq.read_table(dirs[0] + "/data.parquet").to_pydict()
    l = max(c["element_id"]) + 1
    costs = np.full((len(env), l), np.nan)
    for e, j, v in zip(c["env_id"], c["element_id"], c["cost"]):
        costs[idx[e], j] = v
    f = pq.read_table(dirs[1] + "/data.parquet").to_pydict()
    if "element_id" in f:
        raise SystemExit("ipm: phi(x) features only")
    x = np.zeros((len(env), len(f["phi"][0])))
    for e, row in zip(f["env_id"], f["phi"]):
        x[idx[e]] = row
    tr = np.where(split == "train")[0]
    losses = costs[tr] - costs[tr].min(1, keepdims=True)
    act = losses.max(1) > 0
    xt = x[tr]
    mu, sd = xt.mean(0), xt.std(0)
    sd[(sd <= 1e-12 * np.maximum(np.abs(mu), 1e-300)) | (sd == 0)] = 1.0
    xs = np.hstack([(xt[act] - mu) / sd, np.ones((act.sum(), 1))])
    return xs, losses[act]


def ipm_hinge(xs, losses, lam, tol=1e-9, max_iter=100):
    from scipy.linalg import cho_factor, cho_solve

    n, l = losses.shape
    k0 = xs @ xs.T
    ev, v = np.linalg.eigh(k0)
    keep = ev > 1e-11 * ev.max()
    z = v[:, keep] * np.sqrt(ev[keep])
    r = z.shape[1]
    kk = z @ z.T
    idx = [np.where(losses[:, j] > 0)[0] for j in range(l)]
    up = [losses[idx[j], j] for j in range(l)]
    nv = sum(len(u) for u in up)

    def centred(a):
        y = np.stack([z[idx[j]].T @ a[j] for j in range(l)])
        return y - y.mean(0)

    def certify(a):
        yc = centred(a)
        w = -yc / lam
        s = z @ w.T
        hinge = sum((up[j] * np.maximum(1 + s[idx[j], j], 0)).sum() for j in range(l))
        j_primal = hinge + lam / 2 * (w * w).sum()
        dual = sum(x.sum() for x in a) - (yc * yc).sum() / (2 * lam)
        return j_primal, dual, s

    a = [0.5 * u for u in up]
    zl = [np.ones_like(u) for u in up]
    zh = [np.ones_like(u) for u in up]
    for it in range(max_iter):
        jp, dual, s = certify(a)
        if jp - dual <= tol * abs(jp):
            return jp, dual, it
        g = [-(1 + s[idx[j], j]) for j in range(l)]
        mu = sum((a[j] * zl[j]).sum() + ((up[j] - a[j]) * zh[j]).sum() for j in range(l)) / (2 * nv)
        dg = [zl[j] / a[j] + zh[j] / (up[j] - a[j]) for j in range(l)]
        facs = [cho_factor(np.diag(dg[j]) + kk[np.ix_(idx[j], idx[j])] / lam) for j in range(l)]
        t_mat = sum(z[idx[j]].T @ cho_solve(facs[j], z[idx[j]]) for j in range(l))
        schur = cho_factor(l * lam * np.eye(r) - t_mat)

        def newton(rhs):
            t = sum(z[idx[j]].T @ cho_solve(facs[j], rhs[j]) for j in range(l))
            y = cho_solve(schur, lam * t)
            return [cho_solve(facs[j], rhs[j] + z[idx[j]] @ y / lam) for j in range(l)]

        def direction(sig_mu, cl=None, ch=None):
            rl = [sig_mu - a[j] * zl[j] - (0 if cl is None else cl[j]) for j in range(l)]
            rh = [sig_mu - (up[j] - a[j]) * zh[j] - (0 if ch is None else ch[j]) for j in range(l)]
            rhs = [-(g[j] - zl[j] + zh[j]) + rl[j] / a[j] - rh[j] / (up[j] - a[j]) for j in range(l)]
            da = newton(rhs)
            dzl = [(rl[j] - zl[j] * da[j]) / a[j] for j in range(l)]
            dzh = [(rh[j] + zh[j] * da[j]) / (up[j] - a[j]) for j in range(l)]
            return da, dzl, dzh

        def max_step(da, dzl, dzh):
            t = 1.0
            for j in range(l):
                for val, dv in ((a[j], da[j]), (up[j] - a[j], -da[j]), (zl[j], dzl[j]), (zh[j], dzh[j])):
                    neg = dv < 0
                    if neg.any():
                        t = min(t, float((-val[neg] / dv[neg]).min()))
            return t

        da, dzl, dzh = direction(0.0)
        ta = max_step(da, dzl, dzh)
        mu_aff = sum(((a[j] + ta * da[j]) * (zl[j] + ta * dzl[j])).sum()
                     + ((up[j] - a[j] - ta * da[j]) * (zh[j] + ta * dzh[j])).sum() for j in range(l)) / (2 * nv)
        sig = (mu_aff / mu) ** 3
        da, dzl, dzh = direction(sig * mu, [da[j] * dzl[j] for j in range(l)], [-da[j] * dzh[j] for j in range(l)])
        t = min(1.0, 0.99 * max_step(da, dzl, dzh))
        a = [a[j] + t * da[j] for j in range(l)]
        zl = [zl[j] + t * dzl[j] for j in range(l)]
        zh = [zh[j] + t * dzh[j] for j in range(l)]
    jp, dual, _ = certify(a)
    return jp, dual, max_iter


def main():
    if sys.argv[1] == "cvxpy":
        run_cvxpy(sys.argv[2])
    elif sys.argv[1] == "ipm":
        xs, losses = load_level1(sys.argv[2])
        for lam in map(float, sys.argv[3:]):
            t = time.time()
            jp, dual, it = ipm_hinge(xs, losses, lam)
            print(f"hinge {lam!r} {jp!r} {dual!r} {(jp - dual) / jp:.3e} {it} {time.time() - t:.1f}", flush=True)
    else:
        raise SystemExit("usage: level_reference.py cvxpy PROBLEM.json | ipm COSTS,FEATURES,SPLIT LAMBDA...")


if __name__ == "__main__":
    main()
