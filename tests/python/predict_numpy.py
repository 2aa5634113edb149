"""lp's scores from the level Parquet files with numpy: the README's lines, checked.

Usage: predict_numpy.py STATUS_JSON ROOT
STATUS_JSON is the output of `lp status CONFIG --json`; ROOT the project root.
Prints one JSON object: for every learned method whose level scorers depend on the
features alone (conseqopt, loss_regression), per level, {env_id: [element, score]}.
"""
import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd

status = json.loads(Path(sys.argv[1]).read_text())
root = Path(sys.argv[2])
path = {s["stage"]: root / s["path"] for s in status["stages"]}


# --- the README's lines (README "Reading artifacts": lp's scores with numpy) ---
def scores(features, weights):
    """s_ij for every environment of `features` (the features table) from one method's
    rows of a train_level@k data table; returns (env_ids, n x L scores)."""
    f = features.sort_values([c for c in ("env_id", "element_id") if c in features])
    w = weights.sort_values("element_id")
    z = (np.stack(f.phi) - w["mean"].iloc[0]) / w["scale"].iloc[0]  # training standardisation
    beta = np.stack(w.beta)
    if "element_id" in f:  # phi(x, xi): one shared beta on features centred over the library
        z = z.reshape(-1, f.element_id.max() + 1, z.shape[1])
        s = (z - z.mean(axis=1, keepdims=True)) @ beta[0]
    else:  # phi(x): per element, beta_j for the standardised features, then the bias
        s = z @ beta[:, :-1].T + beta[:, -1]
    return f.env_id.unique(), s


features = pd.read_parquet(path["features"] / "data.parquet")
level = pd.read_parquet(path["train_level@1"] / "data.parquet")
square = level[(level.method == "conseqopt") & (level.surrogate == "square")]
env_ids, s = scores(features, square)
element = s.argmax(axis=1)  # ties go to the lowest element id, as in lp
# --- end of the README's lines ---

out = {}
levels = sorted(k for k in path if k.startswith("train_level@"))
for name in levels:
    k = int(name.split("@")[1])
    t = pd.read_parquet(path[name] / "data.parquet")
    for (method, surrogate), w in t.groupby(["method", "surrogate"]):
        if method not in ("conseqopt", "loss_regression"):
            continue  # appended features (eq. 25) depend on the earlier levels' elements
        bias = "element_id" not in features
        if len(w.beta.iloc[0]) != len(features.phi.iloc[0]) + bias:
            continue  # train.element_weights: extra columns, see the README
        env_ids, s = scores(features, w)
        e = s.argmax(axis=1)
        key = f"{method}/{surrogate}/{k}"
        out[key] = {
            str(int(i)): [int(j), float(s[r, j])] for r, (i, j) in enumerate(zip(env_ids, e))
        }
print(json.dumps({"ok": True, "lists": out, "readme_elements": len(element)}))
