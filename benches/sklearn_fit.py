#!/usr/bin/env python3
"""scikit-learn's regressor on a rafsim dataset, for `rafsim bench rf` and `rafsim bench mlp`.

Reads DATASET/images.csv (approach 1's 49 x 7 matrix per image), makes the same 85/15 split as
rafsim (the split indices come in a file written by `rafsim bench`), trains one regressor per
target (x, y, theta) and prints one JSON line on stdout: training seconds (in all and per target),
response ms per image, MAE per target. On stderr, one line as each target starts and finishes. MODEL is
- rf: RandomForestRegressor(n_jobs=2, random_state=0), scikit-learn's defaults otherwise;
- mlp: MLPRegressor(random_state=0) with its defaults, inputs and target standardised as
  rafsim's (StandardScaler, TransformedTargetRegressor); the three targets one after another,
  each on as many cores as numpy's BLAS takes.

Usage: sklearn_fit.py DATASET SPLIT_FILE [rf|mlp]
"""
import json
import sys
import time

import numpy as np
import pandas as pd
from sklearn.compose import TransformedTargetRegressor
from sklearn.ensemble import RandomForestRegressor
from sklearn.neural_network import MLPRegressor
from sklearn.pipeline import make_pipeline
from sklearn.preprocessing import StandardScaler


def make(model):
    if model == "rf":
        return RandomForestRegressor(n_jobs=2, random_state=0)
    if model == "mlp":
        return TransformedTargetRegressor(
            regressor=make_pipeline(StandardScaler(), MLPRegressor(random_state=0)),
            transformer=StandardScaler(),
        )
    raise SystemExit(f"unknown model {model!r} (rf or mlp)")


def main():
    data, split_file = sys.argv[1], sys.argv[2]
    model = sys.argv[3] if len(sys.argv) > 3 else "rf"
    df = pd.read_csv(f"{data}/images.csv")
    with open(split_file) as f:
        split = json.load(f)
    # Rows are matched by image index, the first column.
    by_image = {int(v): i for i, v in enumerate(df["image"].to_numpy())}
    train = [by_image[i] for i in split["train"]]
    test = [by_image[i] for i in split["test"]]
    x = df.iloc[:, 4:].to_numpy(dtype=np.float64)
    targets = {"x": df["x"].to_numpy(), "y": df["y"].to_numpy(), "theta_deg": df["theta_deg"].to_numpy()}
    out = {"train_rows": len(train), "test_rows": len(test), "features": x.shape[1], "mae": {},
           "train_seconds_per_target": {}}
    train_s = 0.0
    response_s = 0.0
    for name, y in targets.items():
        reg = make(model)
        print(f"scikit-learn {model}: fitting {name} ...", file=sys.stderr, flush=True)
        t = time.perf_counter()
        reg.fit(x[train], y[train])
        fit_s = time.perf_counter() - t
        train_s += fit_s
        t = time.perf_counter()
        pred = reg.predict(x[test])
        predict_s = time.perf_counter() - t
        response_s += predict_s
        out["mae"][name] = float(np.mean(np.abs(pred - y[test])))
        out["train_seconds_per_target"][name] = fit_s
        # One line per target as it finishes, so that a run of hours shows where it is and a
        # run cut short still leaves what it measured.
        print(
            f"scikit-learn {model}: {name} fitted in {fit_s:.1f} s, predicted in {predict_s:.2f} s, "
            f"MAE {out['mae'][name]:.5f}",
            file=sys.stderr,
            flush=True,
        )
    out["train_seconds"] = train_s
    out["response_ms_per_image"] = 1000.0 * response_s / max(len(test), 1)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
