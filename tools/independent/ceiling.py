"""How much of constant velocity's error a simple model fitted on the same traffic removes.

    python ceiling.py FILE.csv [FILE.csv ...]      (NGSIM layout, as convert.py writes; numpy)

Per file: samples every 1 s with 3 s of history and 5 s of future, velocities from 0.5 s
backward differences of the positions (as a tracker would have them); a ridge regression of
the future displacement minus constant velocity on the target's own speed history, its
leader and its lane, fitted on the vehicles with even ids and scored on the odd ones. The
scores say what the traffic of a file lets any model reach at 5 s, for reading a network's
ratio to constant velocity on it: a ratio the ridge reaches is not beyond the data.
Constant velocity here uses the script's velocity estimate, so compare ratios, not metres,
with `lanecast eval`.
"""
import csv
import sys

import numpy as np

FT = 0.3048
HORIZONS = range(1, 6)
OWN = ["vx", "dv1", "dv2", "dv3", "vy", "dy1"]
LEADER = ["dvl", "gap", "igap", "ttc"]
LANES = [f"lane{k}" for k in range(1, 7)]
FEATURES = ["one"] + OWN + LEADER + ["truck"] + LANES


def tracks(path):
    rows = {}
    with open(path) as f:
        for r in csv.DictReader(f):
            rows.setdefault(int(r["Vehicle_ID"]), []).append((
                int(r["Frame_ID"]), float(r["Local_Y"]) * FT, float(r["Local_X"]) * FT,
                int(r["Lane_ID"]), int(r["Preceding"]), float(r["Space_Headway"]) * FT,
                int(r["v_Class"])))
    return {vid: np.array(sorted(rs), dtype=float) for vid, rs in rows.items()}


def samples(tr):
    index = {(vid, int(fr)): i for vid, a in tr.items() for i, fr in enumerate(a[:, 0])}
    X, Y, CV, ids = [], [], [], []
    for vid, a in tr.items():
        if len(a) < 80 or not np.all(np.diff(a[:, 0]) == 1):
            continue
        x, y = a[:, 1], a[:, 2]
        for t in range(30, len(a) - 50, 10):
            vx, vy = (x[t] - x[t - 5]) / 0.5, (y[t] - y[t - 5]) / 0.5
            mean_v = [(x[t] - x[t - k]) / (k / 10) for k in (10, 20, 30)]
            vl, gap = vx, 200.0
            j = index.get((int(a[t, 4]), int(a[t, 0])))
            if a[t, 4] and j is not None and j >= 5:
                b = tr[int(a[t, 4])]
                vl, gap = (b[j, 1] - b[j - 5, 1]) / 0.5, min(a[t, 5], 200.0)
            X.append([1, vx, vx - mean_v[0], vx - mean_v[1], vx - mean_v[2], vy, y[t] - y[t - 10],
                      vl - vx, gap, 1 / max(gap, 2), (vl - vx) / max(gap, 2), a[t, 6] == 3]
                     + [a[t, 3] == k for k in range(1, 7)])
            Y.append([(x[t + 10 * h] - x[t], y[t + 10 * h] - y[t]) for h in HORIZONS])
            CV.append([(vx * h, vy * h) for h in HORIZONS])
            ids.append(vid)
    return np.array(X, float), np.array(Y), np.array(CV), np.array(ids)


def rmse(err):
    return np.sqrt((err ** 2).sum(-1).mean(0))


def main(path):
    X, Y, CV, ids = samples(tracks(path))
    fit, test = ids % 2 == 0, ids % 2 == 1
    mu, sd = X[fit].mean(0), X[fit].std(0) + 1e-9
    mu[0], sd[0] = 0.0, 1.0
    Z = (X - mu) / sd
    R = (Y - CV).reshape(len(Y), -1)
    cv = rmse(Y[test] - CV[test])
    cv_along = np.sqrt(((Y[test] - CV[test])[..., 0] ** 2).mean(0))
    print(f"{path}: {test.sum()} scored samples; constant velocity at 5 s {cv[-1]:.2f} m")
    for name, keep in [("own history, leader, lane", FEATURES), ("own history only", ["one"] + OWN)]:
        cols = [FEATURES.index(f) for f in keep]
        Zk = Z[:, cols]
        W = np.linalg.solve(Zk[fit].T @ Zk[fit] + np.eye(len(cols)), Zk[fit].T @ R[fit])
        pred = CV[test] + (Zk[test] @ W).reshape(-1, len(HORIZONS), 2)
        err, along = rmse(Y[test] - pred), np.sqrt(((Y[test] - pred)[..., 0] ** 2).mean(0))
        print(f"  ridge on {name:26s} 5 s {err[-1]:.2f} m, ratio {err[-1] / cv[-1]:.2f}; "
              f"along the road {along[-1]:.2f} m (constant velocity {cv_along[-1]:.2f})")


if __name__ == "__main__":
    for p in sys.argv[1:]:
        main(p)
