"""Your own data stream: learn a regression online with OGPoE behind an OnlineLearner, predicting
while it trains, then save the model.

The data are a CSV with D input columns and one output column (a header line is skipped), in
the order your robot produced them. Without ``--csv`` a stream of a simulated 7-DoF arm is
written first (inverse dynamics: 21 inputs q, q', q'', joint-1 torque). Run::

    python examples/own_stream.py [--csv data.csv] [--batch 20] [--lam 3.5] [--rate 5]
                                  [--out model.npz]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from continuumkit.learning import OGPoE, OnlineLearner


def simulated_csv(path: Path, n: int = 1200) -> Path:
    from continuumkit.sim.arm import sarcos_like_stream

    data = sarcos_like_stream(n_train=n, n_test=1, seed=0)
    y, _ = data.target(1)
    header = ",".join([f"x{i}" for i in range(data.X_train.shape[1])] + ["y"])
    np.savetxt(path, np.c_[data.X_train, y], delimiter=",", header=header, comments="")
    return path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--csv", type=Path, help="inputs then output per row (default: simulated)")
    ap.add_argument("--batch", type=int, default=20, help="samples per submitted batch")
    ap.add_argument("--lam", type=float, default=3.5, help="DP-means cluster size (std. units)")
    ap.add_argument("--inducing", type=int, default=30, help="inducing inputs per expert")
    ap.add_argument("--rate", type=float, default=5.0, help="batches per second")
    ap.add_argument("--out", type=Path, default=None, help="where to save the model (.npz)")
    args = ap.parse_args(argv)
    tmp = Path(tempfile.mkdtemp())
    path = args.csv or simulated_csv(tmp / "stream.csv")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    X, y = data[:, :-1], data[:, -1]
    print(f"{path}: {X.shape[0]} samples, {X.shape[1]} inputs")

    # the stream's scale, if you know your workspace; here: the whole file's
    model = OGPoE(
        num_inducing=args.inducing,
        cluster_size=args.lam,
        input_scale=(X.mean(0), X.std(0) + 1e-12),
        max_iter=50,
    )
    errors = []
    # the first model, and every update program a merged update of up to 4 batches needs
    # compiled now (seconds) rather than in the middle of the stream
    model.partial_fit(X[: args.batch], y[: args.batch]).warm_up(4 * args.batch)
    with OnlineLearner(model, max_merge=4 * args.batch) as learner:
        for lo in range(args.batch, X.shape[0], args.batch):
            Xb, yb = X[lo : lo + args.batch], y[lo : lo + args.batch]
            # predict the batch before it is learned, from the last complete model (never waits)
            errors.append(learner.predict(Xb) - yb)
            learner.submit(Xb, yb)
            time.sleep(1.0 / args.rate)  # the producer's own rate
        print(f"served model lag at the end: {learner.lag_s:.2f} s, backlog {learner.backlog}")
    e = np.concatenate(errors)
    print(
        f"{model.n_experts} experts; one-step-ahead RMSE {np.sqrt(np.mean(e**2)):.3f} "
        f"(output sd {y.std():.3f})"
    )
    out = model.save(args.out or tmp / "model.npz")
    again = OGPoE.load(out)
    assert np.array_equal(again.predict(X[:5]), model.predict(X[:5]))  # exact round trip
    print("saved to", out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
