"""Reads lp artifacts with real pandas and polars and checks the documented schema.

Usage: read_artifacts.py STATUS_JSON ROOT
STATUS_JSON is the output of `lp status CONFIG --json`; ROOT the project root.
Prints one JSON object with what was checked, and the values it read so that
the caller can
compare them with lp's own reader (floats as their shortest round-trip text,
repr(), which Rust's parser reads back exactly; NaN as null); exits non-zero on
any mismatch.
"""
import json
import math
import sys
from pathlib import Path

import pandas as pd
import polars as pl
import pyarrow.parquet as pq

status = json.loads(Path(sys.argv[1]).read_text())
root = Path(sys.argv[2])
paths = {s["stage"]: root / s["path"] for s in status["stages"]}

# Documented schemas (README "Reading artifacts"): column -> (polars dtype, pandas dtype kind).
expected = {
    "sample": {"env_id": (pl.UInt32, "u"), "split": (pl.String, "O")},
    "costs": {"env_id": (pl.UInt32, "u"), "element_id": (pl.UInt32, "u"), "cost": (pl.Float64, "f")},
    "split": {"env_id": (pl.UInt32, "u"), "split": (pl.String, "O")},
    "library": {"element_id": (pl.UInt32, "u"), "name": (pl.String, "O")},
}
checked = {}
for stage, cols in expected.items():
    f = paths[stage] / "data.parquet"
    df = pl.read_parquet(f)
    pdf = pd.read_parquet(f)
    for col, (pl_type, pd_kind) in cols.items():
        assert df.schema[col] == pl_type, (stage, col, df.schema[col])
        kind = pdf[col].dtype.kind
        # pandas may map strings to its string dtype depending on version.
        assert kind == pd_kind or (pd_kind == "O" and str(pdf[col].dtype) in ("string", "str")), (stage, col, pdf[col].dtype)
    assert len(df) == len(pdf)
    meta = pq.read_metadata(f).metadata
    assert meta[b"lp.stage"].decode() == stage, meta
    checked[stage] = len(df)

# Features: phi is a fixed-size list of f64.
f = paths["features"] / "data.parquet"
df = pl.read_parquet(f)
assert isinstance(df.schema["phi"], pl.Array), df.schema
assert df.schema["phi"].inner == pl.Float64
pdf = pd.read_parquet(f)
assert len(pdf["phi"].iloc[0]) == df.schema["phi"].size
checked["features"] = len(df)

# Joins work as documented: costs x split.
costs = pl.read_parquet(paths["costs"] / "data.parquet")
split = pl.read_parquet(paths["split"] / "data.parquet")
j = costs.join(split, on="env_id")
assert set(j["split"].unique()) == {"train", "validation", "test"}


# The report's table against the static list, recomputed with pandas from evaluate's
# predictions: per environment, min cost over levels 1..k minus the oracle's cost, the
# learned list's minus the static list's.
against = pd.read_parquet(paths["report"] / "against_static.parquet")
preds = pd.read_parquet(paths["evaluate"] / "predictions.parquet")
# Exactly one row per learned list (every method with predictions but the oracle and the
# static list itself), list size and split (test, validation).
learned = preds[~preds.method.isin(["oracle", "static"])][["method", "surrogate"]].drop_duplicates()
budget = int(preds.level.max())
want = {(m, s, k, split) for m, s in learned.itertuples(index=False)
        for k in range(1, budget + 1) for split in ("test", "validation")}
have = list(zip(against.method, against.surrogate, against.list_size, against.split))
assert len(have) == len(set(have)) and set(have) == want, (sorted(have), sorted(want))
for split, rows in against.groupby("split"):
    p = preds[preds.split == split]
    best = p[p.method == "oracle"].groupby("env_id").cost.min()

    def loss(method, surrogate, k):
        q = p[(p.method == method) & (p.surrogate == surrogate) & (p.level <= k)]
        return q.groupby("env_id").cost.min() - best

    for r in rows.itertuples():
        d = (loss(r.method, r.surrogate, r.list_size) - loss("static", "none", r.list_size)).dropna()
        assert len(d) == r.n, (r, len(d))
        assert abs(d.mean() - r.diff) <= 1e-12 * max(1.0, abs(r.diff)), (r, d.mean())
        assert ((d < 0).sum(), (d > 0).sum()) == (r.better, r.worse), r
        # A percentile interval of resampled means lies within the differences' range.
        assert d.min() <= r.ci_low <= r.ci_high <= d.max(), r
checked["report.against_static"] = len(against)


def text(xs):
    return [None if math.isnan(x) else repr(float(x)) for x in xs]


# The values, read by the two libraries in turn, for the caller to compare.
level = pd.read_parquet(paths["train_level@1"] / "data.parquet")
metrics = pl.read_parquet(paths["evaluate"] / "data.parquet")
values = {
    "costs.cost": text(costs["cost"].to_list()),
    "costs.env_id": [int(x) for x in pd.read_parquet(paths["costs"] / "data.parquet")["env_id"]],
    "features.phi": text([v for row in pdf["phi"] for v in row]),
    "train_level@1.beta": text([v for row in level["beta"] for v in row]),
    "train_level@1.iterations": [int(x) for x in level["iterations"]],
    "train_level@1.converged": [bool(x) for x in level["converged"]],
    "evaluate.gap_remaining": text(metrics["gap_remaining"].to_list()),
    "evaluate.method": metrics["method"].to_list(),
}
print(json.dumps({"ok": True, "rows": checked, "values": values}))
