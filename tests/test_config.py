"""The config vocabulary: one name and one default per setting, checked against the profiles and the
notebooks' ``parameters`` cells; the migration of the first file formats."""
from __future__ import annotations

import json
import shutil
from dataclasses import fields
from pathlib import Path

import pytest
import torch

from offroadlib.method.checkpoint import migrate_config
from offroadlib.config import AugmentConfig, EncoderConfig, StudyParameters, TrainConfig, at_width, config_from_dict
from offroadlib.errors import OffroadError
from offroadlib.study import plan

FIXTURE = Path(__file__).parent / "fixtures" / "model_v1"  # written by the code of commit 0fb9ac4
STUDY = {f.name for f in fields(StudyParameters)}
NOTEBOOKS = sorted(plan.DEFAULT_NOTEBOOKS.glob("[0-9][0-9]_*.ipynb"))


def _plain(v):
    return list(v) if isinstance(v, tuple) else v


@pytest.mark.parametrize("nb", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_parameters_are_study_parameters_with_their_defaults(nb):
    declared = {k: v for k, v in plan.notebook_parameters(nb).items() if k not in plan.INJECTED}
    unknown = sorted(set(declared) - STUDY)
    assert not unknown, f"{nb.name}: parameters not in offroadlib.config.StudyParameters: {unknown}"
    defaults = StudyParameters.defaults()
    differ = {k: (v, defaults[k]) for k, v in declared.items() if _plain(v) != _plain(defaults[k])}
    assert not differ, f"{nb.name}: parameters cell (value, StudyParameters default) disagree: {differ}"


@pytest.mark.parametrize("name", plan.PROFILES)
def test_profile_keys_are_study_parameters_of_the_right_type(name):
    params = plan.load_profile(name)["parameters"]
    unknown = sorted(set(params) - STUDY)
    assert not unknown, f"profile {name}: keys not in offroadlib.config.StudyParameters: {unknown}"
    defaults = StudyParameters.defaults()
    for k, v in params.items():
        d = defaults[k]
        ok = (isinstance(v, (list, tuple)) if isinstance(d, tuple) else
              isinstance(v, (int, float)) and not isinstance(v, bool) if isinstance(d, float) else
              type(v) is type(d))
        assert ok, f"profile {name}: {k}={v!r} is not of the default's type ({type(d).__name__})"


def test_every_study_parameter_is_used_by_a_notebook():
    used = set().union(*(plan.notebook_parameters(nb) for nb in NOTEBOOKS))
    assert not STUDY - used, f"StudyParameters no notebook declares: {sorted(STUDY - used)}"


def test_study_defaults_are_the_library_defaults():
    """A training key of the study defaults to the TrainConfig field of the same name (one source)."""
    import torch

    from offroadlib.device import use_bf16

    s, t = StudyParameters(), TrainConfig()
    for k in STUDY & {f.name for f in fields(TrainConfig)} - {"bf16"}:
        assert getattr(s, k) == getattr(t, k), k
    assert use_bf16(s.bf16, torch.device("cpu")) is t.bf16  # the study's setting (auto / on / off) -> the flag
    assert at_width(s.fg_size_1920, 640) == t.fg_size  # the 640 px default, given at 1920 px
    assert s.cross_n_neg == t.n_neg


def test_train_config_nests_augment_and_extends_encoder_config():
    t = TrainConfig(augment=AugmentConfig(hue=0.1), steps=7, steps_per_epoch=3)
    enc = {f.name for f in fields(EncoderConfig)}
    assert isinstance(t, EncoderConfig) and enc <= {f.name for f in fields(TrainConfig)}
    assert not {f.name for f in fields(AugmentConfig)} & {f.name for f in fields(TrainConfig)}  # no repeated fields
    assert t.epochs == 3 and t.encoder_config() == EncoderConfig()
    assert TrainConfig.from_dict(t.to_dict()) == t and t.to_dict()["augment"]["hue"] == 0.1
    assert TrainConfig.from_dict({"augment": None}).augment is None
    assert config_from_dict(EncoderConfig(dim=8).to_dict()) == EncoderConfig(dim=8)
    assert type(config_from_dict({"dim": 8, "n_neg": 2})) is TrainConfig
    with pytest.raises(OffroadError, match="augment"):
        TrainConfig.from_dict({"augment": "yes"})
    with pytest.raises(OffroadError, match="probability"):
        TrainConfig.from_dict({"augment": {"grey": 2}})
    with pytest.raises(OffroadError, match="unknown augment config key"):
        TrainConfig.from_dict({"augment": {"gray": 0.1}})


def test_migrate_config_of_the_first_format():
    old = json.loads((FIXTURE / "model.json").read_text())["config"]
    assert "epochs" in old and "grey" in old  # the fixture really is the old vocabulary
    cfg = TrainConfig.from_dict(migrate_config(old))
    assert cfg.steps == old["epochs"] * old["steps_per_epoch"] and cfg.augment == AugmentConfig(
        **{k: old[k] for k in ("hflip", "vflip", "grey", "brightness", "contrast", "saturation", "hue")})
    off = TrainConfig.from_dict(migrate_config({**old, "augment": False}))
    assert off.augment is None
    assert migrate_config(cfg.to_dict()) == cfg.to_dict()  # today's vocabulary passes unchanged


@pytest.mark.parametrize("which", ["model.safetensors", "checkpoint.pt"])
def test_old_model_files_load_and_give_the_same_embeddings(tmp_path, which):
    from offroadlib.method.checkpoint import load_model

    run = tmp_path / "run"
    shutil.copytree(FIXTURE, run)
    ref = torch.load(run / "reference.pt", weights_only=True)
    model, cfg = load_model(run / which)
    assert isinstance(cfg, TrainConfig) and cfg.steps == 6 and cfg.augment.grey == 0.3 and cfg.augment.hue == 0.05
    with torch.no_grad():
        z = model(ref["x"])
    if which == "model.safetensors":  # the saved model is the weight average; the checkpoint holds the last iterate
        # the same weights give the same embeddings up to the CPU's kernel rounding: exact on the machine that wrote
        # the fixture (a Xeon), within 3e-8 on an AMD EPYC; a wrong or misread weight moves them by orders more
        torch.testing.assert_close(z, ref["z"], rtol=1e-5, atol=1e-6)
    else:
        assert z.shape == ref["z"].shape


def test_old_checkpoint_resumes(tmp_path):
    """A run written in the old format continues (its config migrated, the resume check passes)."""
    from test_train import make_texture_manifest

    from offroadlib.method.checkpoint import load_checkpoint
    from offroadlib.method.train import train

    m = make_texture_manifest(tmp_path / "tex")
    run = tmp_path / "run"
    shutil.copytree(FIXTURE, run)
    old = load_checkpoint(run / "checkpoint.pt")
    cfg = TrainConfig.from_dict({**old["config"], "steps": 9})
    res = train(m, cfg, run, resume=True, progress=False)
    assert [h["step"] for h in res.history] == list(range(1, 10)) and res.log["resumed_from_epoch"] == 2
