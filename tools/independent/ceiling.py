"""How much of constant velocity's error a simple model fitted on the same traffic removes.

    python ceiling.py FILE.csv [FILE.csv ...]      (NGSIM layout, as convert.py writes; numpy)
    python ceiling.py DIR/NN_tracks.csv ...        (highD layout: lanecast simulate, highd.py)
    python ceiling.py --fit A[,B...] FILE ...      (fitted on all of A, B..., scored on FILE)
    python ceiling.py --leader A[,B...] FILE ...   (which part of a corpus's fit fails on FILE)

Per file: samples every 1 s with 3 s of history and 5 s of future, velocities from 0.5 s
backward differences of the positions (as a tracker would have them); a ridge regression of
the future displacement minus constant velocity on the target's own speed history, its
leader and its lane, fitted on the vehicles with even ids and scored on the odd ones. The
scores say what the traffic of a file lets any model reach at 5 s, for reading a network's
ratio to constant velocity on it: a ratio the ridge reaches is not beyond the data. With
`--fit` the ridge learns from other traffic (a training corpus) and is scored on every sample of
each file: whether what a corpus teaches a simple model holds on traffic it never saw.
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


def highd_tracks(path):
    """A highD recording resampled to the NGSIM layout's 10 Hz, along its driving direction."""
    meta = {}
    with open(path.replace("_tracks.csv", "_tracksMeta.csv")) as f:
        for r in csv.DictReader(f):
            meta[int(r["id"])] = (int(r["drivingDirection"]), r["class"].lower() == "truck")
    raw = {}
    with open(path) as f:
        for r in csv.DictReader(f):
            raw.setdefault(int(r["id"]), []).append((
                int(r["frame"]), float(r["x"]), float(r["y"]), int(r["laneId"]),
                int(r["precedingId"]), float(r["dhw"])))
    lanes = {d: sorted({row[3] for vid, rs in raw.items() if meta[vid][0] == d for row in rs})
             for d in (1, 2)}
    ranks = {d: {lane: i + 1 for i, lane in enumerate(ls)} for d, ls in lanes.items()}
    out = {}
    for vid, rs in raw.items():
        a = np.array(sorted(rs), dtype=float)
        direction, truck = meta[vid]
        sign = -1.0 if direction == 1 else 1.0
        k = np.arange(np.ceil((a[0, 0] - 1) / 2.5), np.floor((a[-1, 0] - 1) / 2.5) + 1)
        frames = 1 + 2.5 * k
        near = np.searchsorted(a[:, 0], np.floor(frames))
        out[vid] = np.column_stack([
            k, sign * np.interp(frames, a[:, 0], a[:, 1]), sign * np.interp(frames, a[:, 0], a[:, 2]),
            [ranks[direction][int(l)] for l in a[near, 3]], a[near, 4], a[near, 5],
            np.full(len(k), 3.0 if truck else 2.0)])
    return out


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


def load(path):
    return samples((highd_tracks if path.endswith("_tracks.csv") else tracks)(path))


def fit(X, Y, CV, keep):
    """Ridge weights of (future - constant velocity) on the standardised features `keep`."""
    cols = [FEATURES.index(f) for f in keep]
    mu, sd = X.mean(0), X.std(0) + 1e-9
    mu[0], sd[0] = 0.0, 1.0
    Z = ((X - mu) / sd)[:, cols]
    R = (Y - CV).reshape(len(Y), -1)
    W = np.linalg.solve(Z.T @ Z + np.eye(len(cols)), Z.T @ R)
    return lambda X2: (((X2 - mu) / sd)[:, cols] @ W).reshape(-1, len(HORIZONS), 2)


def report(name, Y, CV, pred):
    cv, err = rmse(Y - CV), rmse(Y - pred)
    cv_along = np.sqrt(((Y - CV)[..., 0] ** 2).mean(0))
    along = np.sqrt(((Y - pred)[..., 0] ** 2).mean(0))
    print(f"  ridge on {name:26s} 5 s {err[-1]:.2f} m, ratio {err[-1] / cv[-1]:.2f}; "
          f"along the road {along[-1]:.2f} m (constant velocity {cv_along[-1]:.2f})")


VARIANTS = [("own history, leader, lane", FEATURES), ("own history only", ["one"] + OWN)]


def main(path, fitted=None):
    X, Y, CV, ids = load(path)
    even = ids % 2 == 0
    test = ~even if fitted is None else np.ones(len(ids), bool)
    cv = rmse(Y[test] - CV[test])
    print(f"{path}: {test.sum()} scored samples; constant velocity at 5 s {cv[-1]:.2f} m")
    for k, (name, keep) in enumerate(VARIANTS):
        model = fitted[k] if fitted else fit(X[even], Y[even], CV[even], keep)
        report(name, Y[test], CV[test], CV[test] + model(X[test]))


def fit_on(paths):
    """The ridges fitted on every sample of `paths` (for scoring on other traffic)."""
    parts = [load(p) for p in paths]
    X, Y, CV = (np.concatenate([q[i] for q in parts]) for i in range(3))
    print(f"fitted on {len(X)} samples of {len(paths)} file(s)")
    return [fit(X, Y, CV, keep) for _, keep in VARIANTS]


RELATIVE = ["one", "dv1", "dv2", "dv3", "vy", "dy1"] + LEADER + ["truck"]
GROUPS = {"speed history": ["dv1", "dv2", "dv3"], "lateral": ["vy", "dy1"], "leader": LEADER,
          "constant, truck": ["one", "truck"]}
DVL_EDGES = [-6, -3, -1.5, -0.5, 0.5, 1.5, 3, 6]


def raw_weights(X, Y, CV):
    """Ridge weights on the unscaled RELATIVE features (no speed level, no lane: they transfer)."""
    Z = X[:, [FEATURES.index(f) for f in RELATIVE]]
    sd = Z.std(0) + 1e-9
    sd[0] = 1.0
    R = (Y - CV).reshape(len(Y), -1)
    return np.linalg.solve((Z / sd).T @ (Z / sd) + np.eye(len(sd)), (Z / sd).T @ R) / sd[:, None]


def ratio(W, X, Y, CV):
    pred = (X[:, [FEATURES.index(f) for f in RELATIVE]] @ W).reshape(-1, len(HORIZONS), 2)
    return rmse(Y - CV - pred)[-1] / rmse(Y - CV)[-1]


def label(path):
    """The scenario and layout of a path (`NAME/highd/01_tracks.csv` -> `NAME/highd`)."""
    parts = path.rstrip("/").split("/")
    return "/".join(parts[-3:-1] if parts[-1].endswith("_tracks.csv") else parts[-2:])


def leader_report(corpus, paths):
    """Ratio at 5 s of the corpus's ridge on each file, of the file's own (even ids, scored on
    odd), and of the corpus's with one group of weights taken from the file's own."""
    parts = [load(p) for p in corpus]
    Xc, Yc, CVc = (np.concatenate([q[i] for q in parts]) for i in range(3))
    Wc = raw_weights(Xc, Yc, CVc)
    print(f"{'file':40s} corpus  own  " + "  ".join(f"own {g}" for g in GROUPS))
    files = {}
    for p in paths:
        X, Y, CV, ids = files[p] = load(p)
        even = ids % 2 == 0
        Wf = raw_weights(X[even], Y[even], CV[even])
        row = [ratio(Wc, X[~even], Y[~even], CV[~even]), ratio(Wf, X[~even], Y[~even], CV[~even])]
        for feats in GROUPS.values():
            W = Wc.copy()
            for f in feats:
                W[RELATIVE.index(f)] = Wf[RELATIVE.index(f)]
            row.append(ratio(W, X[~even], Y[~even], CV[~even]))
        print(f"{label(p):40s} " + "  ".join(f"{r:.2f}" for r in row))
    leader_bins([("corpus", (Xc, Yc, CVc))] + [(label(p), d[:3]) for p, d in files.items()])


def leader_bins(named):
    """Mean 5 s residual along the road by gap and leader speed minus own, per named sample set."""
    print(f"mean 5 s residual along the road (m) by leader speed minus own (m/s), bins {DVL_EDGES}")
    for lo, hi in ((5, 15), (15, 30), (30, 60), (60, 199)):
        print(f"gap {lo}-{hi} m")
        for name, (X, Y, CV) in named:
            r, dvl, gap = (Y - CV)[:, -1, 0], X[:, FEATURES.index("dvl")], X[:, FEATURES.index("gap")]
            cells = []
            for a, b in zip(DVL_EDGES[:-1], DVL_EDGES[1:]):
                m = (gap >= lo) & (gap < hi) & (dvl >= a) & (dvl < b)
                cells.append(f"{r[m].mean():6.2f}" if m.sum() >= 30 else "     -")
            print(f"  {name:38s} " + " ".join(cells))


if __name__ == "__main__":
    args = sys.argv[1:]
    if args[:1] == ["--leader"]:
        if len(args) < 3:
            sys.exit("usage: ceiling.py --leader A[,B...] FILE [FILE ...]")
        leader_report(args[1].split(","), args[2:])
        sys.exit(0)
    fitted = None
    if args[:1] == ["--fit"]:
        if len(args) < 3:
            sys.exit("usage: ceiling.py --fit A[,B...] FILE [FILE ...]")
        fitted, args = fit_on(args[1].split(",")), args[2:]
    if not args:
        sys.exit(__doc__)
    for p in args:
        main(p, fitted)
