"""metrics.json's schema: the committed docs match it, it agrees with the runner's required keys, and
it catches what it should (the tiny run is checked against it in tests/test_study.py)."""
from __future__ import annotations

import json
import math

from offroadlib.study import plan, runner, schema


def test_committed_docs_match_the_schema():
    docs = plan.REPO_ROOT / "docs"
    assert (docs / "metrics.md").read_text() == schema.markdown(), "regenerate: python -m offroadlib.study.schema"
    assert json.loads((docs / "metrics.schema.json").read_text()) == schema.json_schema()


def test_every_required_key_is_documented_and_every_notebook_has_a_section():
    for nb, keys in runner.EXPECTED_METRICS.items():
        assert nb in schema.FIELDS, nb
        for k in keys:
            assert schema._documented(nb, k), f"{nb}.{k} is required by the runner but not in the schema"
    assert set(schema.FIELDS) == set(runner.NOTEBOOKS)


def test_check_reports_types_missing_notebooks_and_undocumented_keys():
    good = {"02_training": {"first_loss": 2.0, "final_loss": 1.0, "steps": 5, "train_seconds": 1.0,
                            "query_pos_sim": 0.9, "query_neg_sim": 0.1, "variant": "BG256"},
            "07_cross_scene": {"mean_other_base": 0.7, "mean_other_BG256": math.nan, "mean_other_handcrafted": 0.6},
            "08_real_data": {"available": 1, "rugd_trained.rellis.miou": 0.2}}
    assert schema.check(good, ["02_training"]) == []
    bad = json.loads(json.dumps(good))
    bad["02_training"]["steps"] = 5.5
    bad["07_cross_scene"]["mean_other_BG999"] = 0.1
    bad["08_real_data"]["rugd_trained.mars.score"] = 0.2
    got = schema.check(bad, ["02_training", "04_segmentation"])
    assert "04_segmentation: missing" in got
    assert "02_training.steps: 5.5 is not of type 'integer'" in got
    assert any(g.startswith("07_cross_scene.mean_other_BG999: not in the schema") for g in got)
    assert any(g.startswith("08_real_data.rugd_trained.mars.score: not in the schema") for g in got)


def test_real_flat_scores_keep_only_scalar_scores():
    """08's metrics rows: list-valued fields (``per_frame`` anchor rows, segmentations) never reach
    metrics.json, where they would be undocumented keys (the CI failure of stop 17)."""
    import math

    import numpy as np

    from offroadlib.study.real_data import flat_scores

    flat = flat_scores({"m": {"e": {"accuracy": np.float64(0.5), "n_frames": 3, "miou": None,
                                    "per_frame": [{"frame": 0}], "segs": [object()], "frames": [1]}}})
    assert set(flat) == {"m.e.accuracy", "m.e.n_frames", "m.e.miou"}
    assert flat["m.e.accuracy"] == 0.5 and math.isnan(flat["m.e.miou"])
