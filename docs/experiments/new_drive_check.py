"""Score a trained run on new drives: same-drive vs new-drive anchor R / ARI (issue 13).

Generates each subset's test drive through another world (world seed 2, 10 frames at 320x180, every
frame annotated; the quick profile's test drive) and scores RUN's model with K-means (K = 6) on the
training anchors of DATA/A, against the old same-drive test frames of DATA/<subset> and the new drives.

    .venv/bin/python docs/experiments/new_drive_check.py RUN DATA [OUT]

RUN: a run folder with model/ (e.g. a quick study of the version before issue 13); DATA: its data
folder (quick subsets without drives); OUT: where the test drives go (default /tmp/new_drive_check).
"""
import json
import sys

from offroadlib.evaluation import evaluate as ev
from offroadlib.method.checkpoint import load_model
from offroadlib.data.manifest import load_manifest
from offroadlib.data.synth import generate


def main() -> None:
    run, data = sys.argv[1], sys.argv[2]
    out = sys.argv[3] if len(sys.argv) > 3 else "/tmp/new_drive_check"
    model, cfg = load_model(f"{run}/model")
    fn = ev.encoder_embed_fn(model, cfg)
    train = {s: load_manifest(f"{data}/{s}/manifest.yaml") for s in "ABC"}
    centres, _ = ev.train_centres(fn, train["A"], 6, 0)
    res = {}
    for s in "ABC":
        test = load_manifest(generate(s, 10, 2, f"{out}/{s}_test", width=train[s].calibration.width,
                                      height=train[s].calibration.height, annotated_fraction=0.0, test_fraction=1.0,
                                      lidar=False, depth=False, progress=False))
        res[s] = {}
        for name, (m, split) in {"same_drive": (train[s], "test"), "new_drive": (test, "test")}.items():
            r = ev.anchor_scores(ev.embed_anchors(fn, m, split), centres)
            res[s][name] = {"accuracy": round(r["accuracy"], 4), "ari": round(r["ari"], 4), "n_frames": r["n_frames"]}
    print(json.dumps(res))


if __name__ == "__main__":
    main()
