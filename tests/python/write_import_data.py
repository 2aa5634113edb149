"""Writes one small costs/features dataset as users' tools write it by default.

Usage: write_import_data.py OUTDIR

OUTDIR/<tool>/costs.* and OUTDIR/<tool>/features.* for
- polars:  DataFrame.write_parquet defaults (zstd; strings as large/view
           strings, phi a List(Float64), i.e. a large list);
- pandas:  DataFrame.to_parquet defaults (pyarrow, snappy); the costs rows are
           shuffled, so pandas also writes its index (`__index_level_0__`), and
           `split` is a categorical (dictionary-encoded);
- pyarrow: pyarrow.parquet.write_table defaults (snappy, dictionary pages);
           int32/uint8 ids and wide float32 feature columns;
- csv:     costs written by Python's csv module with a UTF-8 byte-order mark,
           CRLF line ends and every string quoted (a note with a comma in it);
           features by pandas' to_csv(index=False).
All four hold the same numbers (multiples of 1/8, exact in f32), so lp must
give identical costs and features tables for each. OUTDIR/empty/ holds the
costs' header alone, as pandas and polars write it. Prints the tools' versions.
"""
import csv
import json
import sys
from pathlib import Path

import pandas as pd
import polars as pl
import pyarrow as pa
import pyarrow.parquet as pq

out = Path(sys.argv[1])
N, L, D = 30, 4, 3
SPLITS = ["train", "validation", "test"]

env_id, element_id, cost, split, note = [], [], [], [], []
for e in range(N):
    for j in range(L):
        env_id.append(100 + e)
        element_id.append(j)
        # Negative costs are valid (losses are relative).
        cost.append(((e * 7 + j * 3) % 11) / 8 - 0.5)
        split.append(SPLITS[e % 3])
        note.append(f"env {e}, element {j}")
features = {
    "env_id": [100 + e for e in range(N)],
    "phi": [[((e * (k + 2)) % 9) / 4 - 1 for k in range(D)] for e in range(N)],
}
wide = {"env_id": features["env_id"]}
for k in range(D):
    wide[f"f{k}"] = [row[k] for row in features["phi"]]

for tool in ["polars", "pandas", "pyarrow", "csv"]:
    (out / tool).mkdir(parents=True, exist_ok=True)

costs = {"env_id": env_id, "element_id": element_id, "cost": cost, "split": split}

# polars, defaults.
pl.DataFrame({**costs, "note": note}).write_parquet(out / "polars/costs.parquet")
pl.DataFrame(features).write_parquet(out / "polars/features.parquet")

# pandas, defaults; shuffled rows (so the index is written) and a categorical split.
pdf = pd.DataFrame({**costs, "note": note}).sample(frac=1.0, random_state=0)
pdf["split"] = pdf["split"].astype("category")
pdf.to_parquet(out / "pandas/costs.parquet")
pd.DataFrame(features).to_parquet(out / "pandas/features.parquet")

# pyarrow, defaults; narrow integer ids and f32 wide features.
pq.write_table(
    pa.table(
        {
            "env_id": pa.array(env_id, pa.int32()),
            "element_id": pa.array(element_id, pa.uint8()),
            "cost": pa.array(cost, pa.float64()),
            "split": pa.array(split, pa.string()),
        }
    ),
    out / "pyarrow/costs.parquet",
)
pq.write_table(
    pa.table(
        {
            "env_id": pa.array(wide["env_id"], pa.int64()),
            **{f"f{k}": pa.array(wide[f"f{k}"], pa.float32()) for k in range(D)},
        }
    ),
    out / "pyarrow/features.parquet",
)

# Header only: pandas and pyarrow write one row group with no rows (its column chunks
# have a dictionary page and a data page offset of 0); polars writes none.
(out / "empty").mkdir(parents=True, exist_ok=True)
pd.DataFrame(costs).iloc[:0].to_parquet(out / "empty/costs_pandas.parquet", index=False)
pl.DataFrame(costs).head(0).write_parquet(out / "empty/costs_polars.parquet")

# CSV: BOM, CRLF (the csv module's default line end), quoted strings, a quoted comma.
with open(out / "csv/costs.csv", "w", newline="", encoding="utf-8-sig") as f:
    w = csv.writer(f, quoting=csv.QUOTE_NONNUMERIC)
    w.writerow(["env_id", "element_id", "cost", "split", "note"])
    for row in zip(env_id, element_id, cost, split, note):
        w.writerow(row)
pd.DataFrame(wide).to_csv(out / "csv/features.csv", index=False)

print(
    json.dumps(
        {
            "ok": True,
            "polars": pl.__version__,
            "pandas": pd.__version__,
            "pyarrow": pa.__version__,
        }
    )
)
