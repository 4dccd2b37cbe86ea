"""Tests of longdancediff.config beyond its notebook: the presets and their round trips through dicts and JSON, Table 2's
letters, configs stored by earlier versions, the validation of every field, and that the module stands on its own."""
import dataclasses
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from longdancediff.config import (Config, PRESETS, SWITCHES, NUMBER_RANGES, CHOICES, MAX_PARAMS, MAX_TOKENS,
                                  check_config, spelled_out, _n_weights)
from longdancediff.music import FEATURE_SETS
from longdancediff.data import MotionRep

NAN, INF = float("nan"), float("inf")
NBS = Path(__file__).resolve().parents[1] / "nbs"


def _exported_module(nb_path) -> str | None:
    "The module a notebook exports (its `#| default_exp`), or None."
    m = re.search(r"#\|\s*default_exp\s+(\w+)", nb_path.read_text(encoding="utf-8"))
    return m.group(1) if m else None


def test_config_imports_no_later_module():
    "config.py stands on the modules of earlier notebooks alone: no network, loss or training module comes with it."
    code = "import sys, longdancediff.config; print(sorted(m for m in sys.modules if m.startswith('longdancediff.')))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env={**os.environ}).stdout
    loaded = {m.split(".")[1] for m in eval(out)}
    assert {"model", "gtm", "losses", "mi", "train", "sampling"}.isdisjoint(loaded), loaded
    earlier = {_exported_module(p) for p in sorted(NBS.glob("*.ipynb")) if p.stem < "03a_config"} | {"config"}
    assert "config" in loaded and loaded <= earlier, loaded - earlier


def test_the_old_import_path_from_model_still_works():
    import longdancediff.config as config
    from longdancediff.model import Config as C, PRESETS as P, SWITCHES as S, check_config as chk, MAX_GUIDANCE as G
    assert (C, P, S, chk, G) == (config.Config, config.PRESETS, config.SWITCHES, config.check_config, config.MAX_GUIDANCE)


def test_config_size_limits_leave_the_paper_preset_room():
    c = Config.from_preset("paper")
    assert _n_weights(c) < MAX_PARAMS / 20 and c.n_tokens < MAX_TOKENS / 10
    with pytest.raises(ValueError, match="M weights, over the limit"):
        Config.from_preset("paper", d_model=4096, n_layers=64, ff_dim=16384)
    with pytest.raises(ValueError, match="tokens, over the limit"):
        Config.from_preset("paper", music_len=4000, past_len=200)
    assert Config.from_preset("toy", grad_clip=0.0).grad_clip == 0.0            # 0 = no clipping
    assert Config.from_preset("toy", ema_decay=None, mi_lr=None).mi_lr is None


def test_check_config_accepts_every_preset_and_names_the_field():
    for name in PRESETS: check_config(Config.from_preset(name))
    bad = object.__new__(Config)                                   # a config that skipped __post_init__
    for f in dataclasses.fields(Config): object.__setattr__(bad, f.name, getattr(Config(), f.name))
    object.__setattr__(bad, "n_heads", 3)
    with pytest.raises(ValueError, match="d_model=512 must be even and divisible by n_heads=3"): check_config(bad)
    assert spelled_out({"M": False, "I": True}) == {"perceptual_losses": False, "mi": True}


@pytest.mark.parametrize("name", ["toy", "demo", "paper"])
def test_config_presets_roundtrip(name, tmp_path):
    c = Config.from_preset(name)
    assert c.preset == name
    assert Config.from_json(c.to_json()) == c
    assert Config.from_dict(json.loads(json.dumps(c.to_dict()))) == c
    c.to_json(tmp_path / "sub" / "c.json")
    assert Config.from_json(tmp_path / "sub" / "c.json") == c
    assert not list((tmp_path / "sub").glob("*.tmp"))               # atomic write left nothing behind
    assert c.music_dim == FEATURE_SETS[c.feature_set]
    assert c.motion_dim == MotionRep(c.n_joints).dim


def test_config_required_fields():
    "The field names other modules rely on (HELPERS.md) all exist, with the paper's values as defaults."
    c = Config()
    want = dict(preset="paper", fps=60, feature_set="paper", music_dim=438, motion_dim=295, n_joints=24, music_len=240,
                past_len=120, future_len=20, stride=20, music_align="end", d_model=512, n_heads=4, T=1000,
                cond_drop_prob=0.0, guidance_weight=1.0, perceptual_losses=True, gtm=True, shared_embedding=True, mi=True,
                M=True, G=True, S=True, I=True, lambda_mp=1.0, batch_size=126,
                lr=1e-4, weight_decay=0.0, grad_clip=1.0, ema_decay=0.999, seed=0, num_workers=0, sampler="ddim",
                sample_steps=50)
    for k, v in want.items(): assert getattr(c, k) == v, k
    for k in ("n_layers", "ff_dim", "dropout", "schedule", "lambda_pos", "lambda_vel", "lambda_contact", "lambda_mi",
              "steps", "warmup_steps", "log_every", "val_every", "ckpt_every"):
        assert hasattr(c, k), k
    assert c.schedule in ("linear", "cosine")


def test_config_overrides_and_refusals():
    c = Config.from_preset("toy", G=False, ema_decay=None)
    assert c.G is False and c.ema_decay is None and c.preset == "toy"
    assert Config.from_json(c.to_json()) == c
    with pytest.raises(dataclasses.FrozenInstanceError): c.lr = 1.0
    with pytest.raises(ValueError, match="unknown Config field"): Config.from_dict({**c.to_dict(), "bogus": 1})
    with pytest.raises(ValueError, match="unknown preset"): Config.from_preset("large")
    with pytest.raises(ValueError, match="music_dim"): Config.from_preset("paper", feature_set="toy")
    with pytest.raises(ValueError, match="feature_set must be one of .*got .nope."): Config.from_preset("toy", feature_set="nope")
    with pytest.raises(ValueError, match="motion_dim"): Config.from_preset("toy", motion_dim=100)
    with pytest.raises(ValueError, match="sample_steps"): Config.from_preset("toy", sample_steps=101)
    with pytest.raises(ValueError, match="schedule"): Config.from_preset("toy", schedule="quadratic")
    with pytest.raises(ValueError, match="True or False"): Config.from_preset("toy", G=1)
    with pytest.raises(ValueError, match="integer"): Config.from_preset("toy", d_model=64.0)
    with pytest.raises(ValueError, match="cond_drop_prob"): Config.from_preset("toy", cond_drop_prob=1.0)
    with pytest.raises(ValueError, match="t_embed"): Config.from_preset("toy", t_embed="adaln")


def test_config_json_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="no such file"): Config.from_json(tmp_path / "missing.json")
    bad = tmp_path / "bad.json"; bad.write_text("{not json")
    with pytest.raises(ValueError, match="bad.json"): Config.from_json(bad)


def test_config_from_dict_and_json_refusals(tmp_path):
    with pytest.raises(TypeError, match="config must be a dict"): Config.from_dict([1, 2])
    with pytest.raises(ValueError, match=r"unknown Config field\(s\) \['d_modle'\]"):
        Config.from_dict({**Config.from_preset("toy").to_dict(), "d_modle": 3})
    with pytest.raises(IsADirectoryError, match="is a directory"): Config.from_json(tmp_path)
    (tmp_path / "list.json").write_text("[1, 2]")
    with pytest.raises(ValueError, match="list.json: a config file holds a JSON object"): Config.from_json(tmp_path / "list.json")
    (tmp_path / "bin.json").write_bytes(b"\xff\xfe\x00")
    with pytest.raises(ValueError, match="bin.json: not a config file: not UTF-8"): Config.from_json(tmp_path / "bin.json")
    (tmp_path / "nan.json").write_text(json.dumps({"preset": "toy", **{k: v for k, v in PRESETS["toy"].items()}, "lr": NAN}))
    with pytest.raises(ValueError, match="nan.json: lr must be a finite number"): Config.from_json(tmp_path / "nan.json")
    with pytest.raises(ValueError, match="config text: not valid JSON"): Config.from_json("{nope")
    c = Config.from_preset("toy"); out = tmp_path / "c.json"
    c.to_json(out); c.replace(lr=2e-3).to_json(out)                          # atomic, replaces by default
    assert Config.from_json(out).lr == 2e-3 and [p.name for p in tmp_path.iterdir() if p.name.startswith(".ldd-")] == []


def test_unknown_fields_in_overrides_and_replace_name_the_field():
    c = Config.from_preset("toy")
    with pytest.raises(ValueError, match=r"unknown Config field\(s\) \['d_modle'\]; did you mean 'd_model'"): c.replace(d_modle=3)
    with pytest.raises(ValueError, match=r"\['bogus'\]"): Config.from_preset("toy", bogus=1)
    with pytest.raises(ValueError, match="unknown preset 3"): Config.from_preset(3)
    with pytest.raises(ValueError, match="lr must be a finite number"): c.replace(lr=float("inf"))
    assert c.replace(lr=2e-3) == Config.from_preset("toy", lr=2e-3)


def test_preset_is_a_field_and_from_preset_the_constructor():
    assert Config.from_preset("demo").preset == "demo" and Config().preset == "paper"
    assert not callable(Config.preset)                                                # no longer a constructor
    with pytest.raises(ValueError, match="unknown preset 'huge'"): Config.from_preset("huge")


@pytest.mark.parametrize("letter,name", sorted(SWITCHES.items()))
def test_letters_are_accepted_wherever_settings_are_given(letter, name):
    base = Config.from_preset("toy")
    want = base.replace(**{name: False})
    assert getattr(want, letter) is False and getattr(base, letter) is True          # read-only alias of the field
    assert Config.from_preset("toy", **{letter: False}) == want
    assert base.replace(**{letter: False}) == want
    assert Config.from_dict({**{k: v for k, v in base.to_dict().items() if k != name}, letter: False}) == want
    d = base.to_dict(); d[letter] = d.pop(name) and False                            # how checkpoints before the names stored it
    assert Config.from_stored(d) == want and Config.from_json(json.dumps(d)) == want
    assert letter not in want.to_dict() and want.to_dict()[name] is False             # stored under the name
    with pytest.raises(AttributeError): setattr(want, letter, True)                     # FrozenInstanceError
    with pytest.raises(ValueError, match=f"config sets '{name}' twice"): base.replace(**{letter: False, name: True})
    assert base.replace(**{letter: True, name: True}) == base                         # the same value twice is fine


def test_the_removed_past_drop_prob_loads_only_when_off(tmp_path):
    d = Config.from_preset("toy").to_dict()
    assert "past_drop_prob" not in d
    old = {**d, "past_drop_prob": 0.0}                                 # what every earlier preset stored
    assert Config.from_stored(old) == Config.from_preset("toy") and Config.from_json(json.dumps(old)) == Config.from_preset("toy")
    with pytest.raises(ValueError, match="'past_drop_prob' was removed"): Config.from_stored({**d, "past_drop_prob": 0.3})
    with pytest.raises(ValueError, match="unknown Config field"): Config.from_dict(old)    # a new config must not name it


def test_configs_saved_before_new_fields_still_load():
    d = Config.from_preset("demo").to_dict()
    for k in ("aligned_music", "phase_jitter"): d.pop(k)
    old = Config.from_dict(d)
    assert old.aligned_music is False and old.phase_jitter == 0.0
    assert Config.from_preset("paper").aligned_music is False and Config.from_preset("paper").phase_jitter == 0.0
    with pytest.raises(ValueError, match="phase_jitter must be in"): Config.from_preset("demo", phase_jitter=20.0)


def test_old_config_without_later_fields_still_loads():
    d = Config.from_preset("toy").to_dict()
    for k in ("seam_blend", "mi_lr", "phase_jitter", "aligned_music"): d.pop(k)
    assert Config.from_dict(d) == Config.from_preset("toy")


def test_stored_configs_without_padding_or_vel_space_keep_their_old_meaning():
    for name in ("toy", "paper"):
        d = Config.from_preset(name).to_dict()
        for k in ("embed_padding", "vel_space"): d.pop(k)
        old = Config.from_stored(d)
        assert (old.embed_padding, old.vel_space) == ("zeros", "fk")
    assert Config().vel_space == "rep" and Config.from_preset("toy").vel_space == "rep"
    assert Config().embed_padding == "replicate" and Config.from_preset("toy").embed_padding == "replicate"   # benchmarks/experiments/edge_spike.py
    demo = Config.from_preset("demo")
    assert (demo.embed_padding, demo.vel_space, demo.lambda_vel) == ("zeros", "fk", 0.01)


@pytest.mark.parametrize("field,value,message", [
    ("lr", NAN, "lr must be a finite number"), ("lr", 0.0, "lr must be > 0"), ("lr", INF, "lr must be a finite number"),
    ("mi_lr", -1e-3, "mi_lr must be"), ("grad_clip", -1.0, "grad_clip must be"), ("grad_clip", NAN, "grad_clip must be"),
    ("grad_clip", None, "grad_clip must be a number"), ("weight_decay", -0.1, "weight_decay must be"),
    ("dropout", NAN, "dropout must be"), ("cond_drop_prob", -0.1, "cond_drop_prob must be"),
    ("guidance_weight", INF, r"guidance_weight must be a finite number in \[0, 50\]"),
    ("guidance_weight", 51.0, "guidance_weight must be"), ("guidance_weight", -1.0, "guidance_weight must be"),
    ("lambda_pos", NAN, "lambda_pos must be"), ("lambda_mi", -1.0, "lambda_mi must be"), ("ema_decay", 1.0, "ema_decay must be"),
    ("ema_decay", NAN, "ema_decay must be"), ("phase_jitter", NAN, "phase_jitter must be"), ("seed", -1, "seed must be"),
    ("d_model", 1 << 20, "d_model must be an integer in"), ("n_layers", 10_000, "n_layers must be"),
    ("ff_dim", 10**8, "ff_dim must be"), ("music_len", 10**6, "music_len must be"), ("past_len", 10**6, "past_len must be"),
    ("future_len", 10**6, "future_len must be"), ("T", 10**7, "T must be"), ("n_joints", 10**6, "n_joints must be"),
    ("embed_kernel", 10**5 + 1, "embed_kernel must be"), ("mi_codes", 10**7, "mi_codes must be"),
    ("batch_size", 0, "batch_size must be"), ("steps", 2.0, "steps must be an integer"), ("fps", True, "fps must be an integer"),
    ("schedule", 3, "schedule must be a string"), ("ema_decay", "0.9", "ema_decay must be a number or None")])
def test_config_refuses_bad_numbers_by_name(field, value, message):
    with pytest.raises(ValueError, match=message): Config.from_preset("toy", **{field: value})


BAD_BY_KIND = [  # (kind, field, value, message)
    ("type", "gtm", 1, "gtm must be True or False"), ("type", "steps", 2.0, "steps must be an integer"),
    ("type", "lr", "1e-3", "lr must be a number"), ("type", "feature_set", 3, "feature_set must be a string"),
    ("nan", "dropout", float("nan"), "dropout must be a finite number"), ("nan", "lambda_vel", float("nan"), "lambda_vel must be"),
    ("inf", "lambda_mi", float("inf"), "lambda_mi must be a finite number"), ("inf", "guidance_weight", float("-inf"), "guidance_weight must be"),
    ("below", "batch_size", 0, "batch_size must be an integer in [1, 65536]"), ("below", "lr", 0.0, "lr must be > 0"),
    ("below", "ema_decay", 0.0, "ema_decay must be a finite number in (0, 1)"), ("above", "cond_drop_prob", 1.0, "cond_drop_prob must be"),
    ("above", "n_layers", 65, "n_layers must be an integer in [1, 64]"), ("above", "seed", 2**63, "seed must be"),
    ("choice", "schedule", "quadratic", "schedule must be one of"), ("choice", "music_align", "left", "music_align must be one of"),
    ("choice", "t_embed", "film", "t_embed must be one of"), ("choice", "vel_space", "joint", "vel_space must be one of"),
    ("agree", "embed_kernel", 2, "embed_kernel must be odd"), ("agree", "sample_steps", 101, "sample_steps=101 exceeds T=100"),
]


@pytest.mark.parametrize("kind,field,value,msg", BAD_BY_KIND)
def test_validation_refuses_each_kind_of_bad_value(kind, field, value, msg):
    with pytest.raises(ValueError, match=re.escape(msg)): Config.from_preset("toy", **{field: value})


def test_every_numeric_field_is_range_checked_and_every_option_has_choices():
    numeric = {f.name for f in dataclasses.fields(Config) if f.type.startswith(("int", "float"))}
    assert numeric == set(NUMBER_RANGES)                              # no number escapes the table
    strings = {f.name for f in dataclasses.fields(Config) if f.type == "str"} - {"preset"}
    assert strings == set(CHOICES)
    toy = Config.from_preset("toy")
    for k, (lo, hi) in NUMBER_RANGES.items():                          # both ends, for every field
        for bad in (float("nan"), hi * 2 + 1 if hi else 1):
            if isinstance(getattr(toy, k), int) and not isinstance(bad, int) and bad == bad: bad = int(bad)
            with pytest.raises(ValueError, match=k):
                Config.from_preset("toy", **{k: bad})


def test_crafted_checkpoint_config_is_refused_quickly(tmp_path):
    import time
    d = {**Config.from_preset("toy").to_dict(), "d_model": 4096, "n_heads": 4, "n_layers": 64, "ff_dim": 16384}
    t0 = time.perf_counter()
    with pytest.raises(ValueError, match="weights, over the limit"): Config.from_dict(d)
    assert time.perf_counter() - t0 < 1.0
