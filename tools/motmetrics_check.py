#!/usr/bin/env python3
"""MOTA and IDF1 of ground-plane tracks by py-motmetrics, and HOTA by TrackEval, to cross-check
roadtwin's own.

Input: a CSV `frame,kind,id,x,y` (kind `gt` or `hyp`; ignored objects already removed) and the
matching distance in metres. Prints one JSON object: mota, motp, idf1, num_switches, num_misses,
num_false_positives, num_objects, num_matches, and (where trackeval is installed) hota, deta,
assa, loca: TrackEval's HOTA with the similarity max(0, 1 - d / distance), each the mean over
its 19 thresholds."""
import csv
import json
import sys
from collections import defaultdict

import motmetrics as mm
import numpy as np


def main():
    path, max_d = sys.argv[1], float(sys.argv[2])
    frames = defaultdict(lambda: {"gt": [], "hyp": []})
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            frames[int(row["frame"])][row["kind"]].append(
                (int(row["id"]), float(row["x"]), float(row["y"])))
    acc = mm.MOTAccumulator(auto_id=True)
    for k in range(max(frames) + 1 if frames else 0):
        fr = frames.get(k, {"gt": [], "hyp": []})
        g = np.array([[x, y] for _, x, y in fr["gt"]]).reshape(-1, 2)
        h = np.array([[x, y] for _, x, y in fr["hyp"]]).reshape(-1, 2)
        d = np.sqrt(((g[:, None, :] - h[None, :, :]) ** 2).sum(-1)) if len(g) and len(h) \
            else np.empty((len(g), len(h)))
        d[d > max_d] = np.nan
        acc.update([i for i, _, _ in fr["gt"]], [i for i, _, _ in fr["hyp"]], d)
    names = ["mota", "motp", "idf1", "num_switches", "num_misses", "num_false_positives",
             "num_objects", "num_matches"]
    s = mm.metrics.create().compute(acc, metrics=names, name="all")
    out = {n: float(s[n].iloc[0]) for n in names}
    out.update(trackeval_hota(frames, max_d))
    print(json.dumps(out))


def trackeval_hota(frames, max_d):
    # trackeval's package import reports its datasets' missing dependencies (pycocotools,
    # OpenCV: not installed, not needed for HOTA) on stdout, which carries our JSON.
    import contextlib
    try:
        with contextlib.redirect_stdout(sys.stderr):
            from trackeval.metrics import HOTA
    except ImportError:
        return {}
    n = max(frames) + 1 if frames else 0
    gt_map, hyp_map = {}, {}
    data = {"gt_ids": [], "tracker_ids": [], "similarity_scores": [],
            "num_gt_dets": 0, "num_tracker_dets": 0, "num_timesteps": n}
    for k in range(n):
        fr = frames.get(k, {"gt": [], "hyp": []})
        g = np.array([[x, y] for _, x, y in fr["gt"]]).reshape(-1, 2)
        h = np.array([[x, y] for _, x, y in fr["hyp"]]).reshape(-1, 2)
        d = np.sqrt(((g[:, None, :] - h[None, :, :]) ** 2).sum(-1))
        data["similarity_scores"].append(np.maximum(0.0, 1.0 - d / max_d))
        data["gt_ids"].append(np.array([gt_map.setdefault(i, len(gt_map)) for i, _, _ in fr["gt"]], dtype=int))
        data["tracker_ids"].append(np.array([hyp_map.setdefault(i, len(hyp_map)) for i, _, _ in fr["hyp"]], dtype=int))
        data["num_gt_dets"] += len(fr["gt"])
        data["num_tracker_dets"] += len(fr["hyp"])
    data["num_gt_ids"], data["num_tracker_ids"] = len(gt_map), len(hyp_map)
    with contextlib.redirect_stdout(sys.stderr):
        r = HOTA().eval_sequence(data)
    return {k.lower(): float(np.mean(r[k])) for k in ("HOTA", "DetA", "AssA", "LocA")}


if __name__ == "__main__":
    main()
