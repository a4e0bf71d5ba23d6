"""Seed ensembles of the real recipe (tenth session; validation only, no training here: it reads the recipe rows'
seed models).

    PYTHONPATH=. .venv/bin/python docs/experiments/seed_ensemble.py RUNS DATA

RUNS holds RUNS/ycor_default_s<seed>/model for seeds 0-14 (`real_recipe.py row --data ycor --split val --cross
--no-pixels --no-baselines --seeds ... --out OUT`: RUNS = OUT/runs, DATA = OUT/data).

An ensemble of M models, trained alike but for their seed, embeds a window as the members' unit embeddings side by
side, each divided by sqrt(M): a unit vector whose cosine with another window's is the mean of the M members'
cosines. K-means (K = 6) is fitted on the YCOR training anchors embedded the same way, and the YCOR validation
groups and RUGD validation sequences are scored as every recipe row is (argmax cosine, mean per-frame anchor ARI;
RUGD windows scaled to its width). Why it might help: the features of one model follow light and distance across
a frame (error_modes.py); independently trained models need not follow them the same way, and averaging their
similarities keeps what they agree on.

Rows, declared before any was read (three "seeds" each, disjoint members; K-means seed = the row's index):
- ``single``: members {0}, {1}, {2} (the recipe row of this machine, recipe_rows_9.jsonl);
- ``ens3``: members {0, 1, 2}, {3, 4, 5}, {6, 7, 8};
- ``ens5``: members {0..4}, {5..9}, {10..14}.
Rule (the recipe's): a row passes if the mean of its two validation ARIs is at least 0.02 above ``single``'s and
each of its three means lies above each of ``single``'s. If both pass, ens3 is chosen unless ens5 is 0.02 higher
(a tie goes to the cheaper). The single models of seeds 3-14 are printed as context only (the spread of one
model), not as a row of the rule.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from offroadlib.data.manifest import load_manifest
from offroadlib.evaluation.evaluate import anchor_scores, embed_at_width
from offroadlib.method.checkpoint import load_model
from offroadlib.method.cluster import fit_centres, normalize_rows
from offroadlib.method.embed import embed_anchors, encoder_embed_fn

sys.path.insert(0, str(Path(__file__).parent))
from feature_limits import print_rows  # noqa: E402
from recipe_table import verdict  # noqa: E402

ROWS = {"single": [[0], [1], [2]], "ens3": [[0, 1, 2], [3, 4, 5], [6, 7, 8]],
        "ens5": [list(range(0, 5)), list(range(5, 10)), list(range(10, 15))]}


class Ensemble:
    """:data:`~offroadlib.method.embed.EmbedFn` of several members: ``(image, centers (N, 2)) -> (N, M * D)``,
    the members' unit rows side by side, scaled by ``1 / sqrt(M)`` (unit rows again)."""

    def __init__(self, members) -> None:
        self.members = list(members)

    def __call__(self, image: np.ndarray, centers: np.ndarray) -> np.ndarray:
        z = [normalize_rows(np.asarray(f(image, centers), np.float32)) for f in self.members]
        return (np.concatenate(z, 1) / np.sqrt(len(z))).astype(np.float32)


def score(fns: list, yc, ru, kseed: int) -> dict[str, float]:
    """YCOR val and RUGD val ARI of the ensemble of ``fns`` (K-means on its YCOR training anchors)."""
    tw = yc.calibration.width
    c = fit_centres(embed_anchors(Ensemble(fns), yc, "train").features, 6, kseed)
    out = {}
    for dn, m in (("ycor", yc), ("rugd", ru)):
        ens = Ensemble([embed_at_width(f, m.calibration.width, tw) for f in fns])
        out[dn] = anchor_scores(embed_anchors(ens, m, "val"), c)["ari"]
    return out


def main(runs: str, data: str) -> int:
    yc = load_manifest(f"{data}/grouped/ycor/manifest.yaml")
    ru = load_manifest(f"{data}/grouped/rugd/manifest.yaml")
    fns = {}
    for s in range(15):
        model, cfg = load_model(f"{runs}/ycor_default_s{s}/model")
        fns[s] = encoder_embed_fn(model, cfg)
    rows: dict[str, list[float]] = {}
    means: dict[str, list[float]] = {}
    for name, groups in ROWS.items():
        for g, members in enumerate(groups):
            sc = score([fns[s] for s in members], yc, ru, g)
            rows.setdefault(f"{name} ycor val", []).append(sc["ycor"])
            rows.setdefault(f"{name} rugd val", []).append(sc["rugd"])
            means.setdefault(name, []).append((sc["ycor"] + sc["rugd"]) / 2)
            print(f"{name} members {members}: ycor {sc['ycor']:.3f} rugd {sc['rugd']:.3f}", flush=True)
    context = {"ycor": [], "rugd": [], "mean": []}
    for s in range(3, 15):  # one model each, K-means seed = its seed (context only)
        sc = score([fns[s]], yc, ru, s)
        for k, v in (("ycor", sc["ycor"]), ("rugd", sc["rugd"]), ("mean", (sc["ycor"] + sc["rugd"]) / 2)):
            context[k].append(v)
    print_rows(rows, 16)
    for name, v in means.items():
        print(f"{name:16s} mean {np.mean(v):.3f} [{min(v):.3f}, {max(v):.3f}]  rule: {verdict(v, means['single'])}")
    print_rows({f"single s3-14 {k} (context)": v for k, v in context.items()}, 30)
    return 0


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:3]))
