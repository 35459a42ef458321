"""Converts the reference normalisation statistics
(`data/min_max_mean_std_data_window_120_cano_joints24.p`, a pickle/joblib
dict of numpy arrays) into the bundle's `stats.json`:

    {"schema": "omomo.joint_stats.v1",
     "global_jpos_min": [72 floats], "global_jpos_max": [72 floats]}

(omomo::normalize::JointStatsFile).

The Rust side cannot read numpy arrays out of a pickle, hence this step.
Only `global_jpos_min/max` are used by the models (section 1 of the fact
sheet); the velocity statistics are dropped.

Usage: python convert_stats.py STATS.p stats.json   (needs numpy; joblib
only if the file was written by joblib)
"""

import json
import pickle
import sys

import numpy as np


def load(path):
    try:
        with open(path, "rb") as f:
            return pickle.load(f)
    except Exception:
        import joblib  # the reference writes some caches with joblib

        return joblib.load(path)


def main():
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    stats = load(sys.argv[1])
    doc = {"schema": "omomo.joint_stats.v1"}
    for key in ("global_jpos_min", "global_jpos_max"):
        values = np.asarray(stats[key], dtype=np.float64).reshape(-1)
        if values.shape != (72,):
            sys.exit(f"{key} has {values.size} values, expected 72")
        doc[key] = values.tolist()
    with open(sys.argv[2], "w") as f:
        json.dump(doc, f, indent=1)


if __name__ == "__main__":
    main()
