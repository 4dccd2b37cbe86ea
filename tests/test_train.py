"""Training-loop tests: checkpoints, resuming after a kill, NaN handling, and 2-process DDP (gloo) vs one process."""
import json, os, signal, subprocess, sys, time
from pathlib import Path

import pytest
import torch

from longdancediff import train as T
from longdancediff.data import toy_data_dir
from longdancediff.model import Config

torch.set_num_threads(1)

# A very small network on the toy windows: each step takes a few tens of milliseconds.
# The perceptual weights are pinned at 1: with the presets' 0.01 the MI heads' gradients in these 6 tiny steps are
# close to float noise, and Adam (which divides by the gradient's own size) turns summation-order noise into steps,
# so 1 and 2 processes would differ for a reason that has nothing to do with DDP (as for the attention key bias).
TINY = dict(d_model=32, n_layers=1, ff_dim=64, batch_size=8, log_every=1, val_every=4, ckpt_every=3,
            dropout=0.0, warmup_steps=2, ema_decay=0.9, lambda_vel=1.0, lambda_contact=1.0)


def tiny(**kw) -> Config:
    return Config.preset("toy", **{**TINY, **kw})


@pytest.fixture(scope="session")
def toy(tmp_path_factory):
    "A toy dataset with train and val splits, and a music-feature cache (shared with $LDD_CACHE if set)."
    base = Path(os.environ["LDD_CACHE"]) if os.environ.get("LDD_CACHE") else tmp_path_factory.mktemp("ldd-cache")
    data = toy_data_dir(n=6, seconds=6, seed=0, cache_dir=base)
    return data, base / "features"


@pytest.fixture(scope="session")
def reference(toy, tmp_path_factory):
    "An uninterrupted 30-step run that the interrupted ones must reproduce."
    data, feats = toy
    out = tmp_path_factory.mktemp("reference")
    res = T.train(tiny(steps=30), data, out, progress=False, cache_dir=feats)
    return out, res


def states_equal(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def logged_steps(run_dir) -> list[int]:
    return [r["step"] for r in T.read_log(run_dir)]


# ---------------------------------------------------------------- checkpoints

def test_checkpoint_contents_and_safe_loading(reference):
    out, res = reference
    assert res.step == 30 and res.checkpoint == out / "checkpoint.pt" and not res.stopped
    raw = torch.load(out / "checkpoint.pt", weights_only=True)     # nothing but tensors and plain containers
    for k in ("format", "version", "step", "config", "model", "ema", "mi", "optimizer", "normalizer"):
        assert k in raw, k
    ck = T.load_checkpoint(out)
    assert ck["step"] == 30 and ck["config"] == tiny(steps=30)
    assert ck["normalizer"].motion.dim == 295 and ck["normalizer"].music.dim == ck["config"].music_dim
    model, config, norm = T.load_model(out / "checkpoint.pt")
    assert not model.training and config == ck["config"]
    assert all(torch.equal(v, ck["ema"][k]) for k, v in model.state_dict().items())   # EMA weights by default
    c = config
    x0 = model(torch.randn(2, c.music_len, c.music_dim), torch.randn(2, c.past_len, 295),
               torch.randn(2, c.future_len, 295), torch.tensor([0, c.T - 1]))
    assert x0.shape == (2, c.future_len, 295) and torch.isfinite(x0).all()
    assert (out / "config.json").is_file() and Config.from_json(out / "config.json") == config


def test_log_has_every_step_once_and_validation(reference):
    out, _ = reference
    log = T.read_log(out)
    assert [r["step"] for r in log] == list(range(1, 31))
    assert all(k in log[0] for k in ("loss", "recon", "pos", "vel", "contact", "mp", "mi", "lr", "grad_norm"))
    assert [r["step"] for r in log if "val_loss" in r] == [4, 8, 12, 16, 20, 24, 28, 30]
    assert all(torch.isfinite(torch.tensor(r["loss"])) for r in log)


def test_load_checkpoint_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="no such checkpoint"): T.load_checkpoint(tmp_path / "nope.pt")
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="not a readable checkpoint"): T.load_checkpoint(tmp_path / "junk.pt")
    torch.save({"hello": torch.zeros(1)}, tmp_path / "other.pt")
    with pytest.raises(ValueError, match="not a longdancediff checkpoint"): T.load_checkpoint(tmp_path / "other.pt")


class _Evil:
    def __reduce__(self): return (os.system, ("echo pwned > /dev/null",))


def test_load_checkpoint_refuses_code(tmp_path):
    "A crafted checkpoint that would run code under plain pickle is refused by weights_only loading."
    torch.save({"format": T.CHECKPOINT_FORMAT, "version": 1, "model": _Evil()}, tmp_path / "evil.pt")
    with pytest.raises(ValueError, match="not a readable checkpoint"): T.load_checkpoint(tmp_path / "evil.pt")


def test_checkpoint_write_is_atomic(tmp_path, monkeypatch):
    "A failure in the middle of writing leaves the previous checkpoint intact and no temporary file behind."
    path = tmp_path / "checkpoint.pt"
    T.save_checkpoint(path, {"step": 1, "w": torch.ones(3)})
    real_save = torch.save
    def dying_save(obj, fh, *a, **k):
        fh.write(b"half a checkpoint")
        raise OSError("disk full (simulated)")
    monkeypatch.setattr(torch, "save", dying_save)
    with pytest.raises(OSError, match="simulated"): T.save_checkpoint(path, {"step": 2, "w": torch.zeros(3)})
    monkeypatch.setattr(torch, "save", real_save)
    ck = torch.load(path, weights_only=True)
    assert ck["step"] == 1 and torch.equal(ck["w"], torch.ones(3))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["checkpoint.pt"]


# ---------------------------------------------------------------- resuming

def test_stop_and_resume_equals_uninterrupted(toy, reference, tmp_path):
    data, feats = toy
    ref_out, _ = reference
    res = T.train(tiny(steps=30), data, tmp_path, progress=False, cache_dir=feats, stop_after=7)
    assert res.stopped and res.step == 7 and T.load_checkpoint(tmp_path)["step"] == 6
    assert logged_steps(tmp_path) == list(range(1, 8))                # step 7 was logged, not checkpointed
    res = T.train(tiny(steps=30), data, tmp_path, resume=True, progress=False, cache_dir=feats)
    assert res.step == 30 and [r["step"] for r in res.history][0] == 7
    assert logged_steps(tmp_path) == list(range(1, 31))               # step 7 once, no gaps
    a, b = T.load_checkpoint(tmp_path), T.load_checkpoint(ref_out)
    for k in ("model", "ema", "mi"): assert states_equal(a[k], b[k]), k
    assert [r["loss"] for r in T.read_log(tmp_path)] == [r["loss"] for r in T.read_log(ref_out)]


def test_phase_jitter_is_train_only_and_resumes_exactly(toy, reference, tmp_path):
    data, feats = toy
    c = tiny(steps=12, phase_jitter=3.0)
    tr, val, _ = T.build_datasets(c, data, cache_dir=feats)
    assert tr.phase_jitter == 3.0 and val.phase_jitter == 0.0 and tr.jitter_seed == c.seed
    T.train(c, data, tmp_path / "full", progress=False, cache_dir=feats)
    T.train(c, data, tmp_path / "part", progress=False, cache_dir=feats, stop_after=7)
    T.train(c, data, tmp_path / "part", resume=True, progress=False, cache_dir=feats)
    a, b = T.load_checkpoint(tmp_path / "part"), T.load_checkpoint(tmp_path / "full")
    for k in ("model", "ema", "mi"): assert states_equal(a[k], b[k]), k
    losses = [r["loss"] for r in T.read_log(tmp_path / "full")]
    assert [r["loss"] for r in T.read_log(tmp_path / "part")] == losses
    assert losses != [r["loss"] for r in T.read_log(reference[0])][:12]   # the jitter changed what was trained on


def test_kill_and_resume(toy, reference, tmp_path):
    "SIGKILL a training process after its first checkpoint; --resume finishes it exactly like an uninterrupted run."
    data, feats = toy
    ref_out, _ = reference
    cfg = tmp_path / "cfg.json"; tiny(steps=30).to_json(cfg)
    out = tmp_path / "run"
    code = ("import sys, torch; torch.set_num_threads(1)\n"
            "from longdancediff.model import Config; from longdancediff.train import train\n"
            "train(Config.from_json(sys.argv[1]), sys.argv[2], sys.argv[3], progress=False, cache_dir=sys.argv[4])\n")
    proc = subprocess.Popen([sys.executable, "-c", code, str(cfg), str(data), str(out), str(feats)],
                            env={**os.environ, "OMP_NUM_THREADS": "1"}, stderr=subprocess.PIPE)
    try:
        deadline = time.time() + 120
        while not (out / "checkpoint.pt").exists():
            assert proc.poll() is None, f"training ended before its first checkpoint: {proc.stderr.read().decode()[-2000:]}"
            assert time.time() < deadline, "no checkpoint after 120 s"
            time.sleep(0.01)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None: proc.kill()
    killed_at = T.load_checkpoint(out)["step"]
    assert proc.returncode == -signal.SIGKILL and 3 <= killed_at < 30, (proc.returncode, killed_at)
    T.train(tiny(steps=30), data, out, resume=True, progress=False, cache_dir=feats)
    assert logged_steps(out) == list(range(1, 31))
    a, b = T.load_checkpoint(out), T.load_checkpoint(ref_out)
    assert a["step"] == 30
    for k in ("model", "ema", "mi", ): assert states_equal(a[k], b[k]), k
    assert not [p for p in out.iterdir() if p.name.startswith(".")], "a temporary file was left behind"


def test_fresh_run_refuses_existing_checkpoint(toy, reference):
    data, feats = toy
    out, _ = reference
    with pytest.raises(FileExistsError, match="pass resume=True"):
        T.train(tiny(steps=30), data, out, progress=False, cache_dir=feats)


def test_resume_refuses_changed_config(toy, reference):
    data, feats = toy
    out, _ = reference
    with pytest.raises(ValueError, match=r"changed: lr"):
        T.train(tiny(steps=30, lr=5e-3), data, out, resume=True, progress=False, cache_dir=feats)


def test_resume_of_finished_run_is_a_no_op(toy, reference):
    data, feats = toy
    out, _ = reference
    before = (out / "checkpoint.pt").stat().st_mtime_ns
    res = T.train(tiny(steps=30), data, out, resume=True, progress=False, cache_dir=feats)
    assert res.step == 30 and res.history == [] and (out / "checkpoint.pt").stat().st_mtime_ns == before


# ---------------------------------------------------------------- NaN

def test_nan_stops_the_run_and_saves_nothing(toy, tmp_path, monkeypatch):
    data, feats = toy
    calls = {"n": 0}
    real = T.motion_losses
    def poisoned(*a, **k):
        out = real(*a, **k)
        calls["n"] += 1
        if calls["n"] == 5: out["vel"] = out["vel"] * float("nan")
        return out
    monkeypatch.setattr(T, "motion_losses", poisoned)
    with pytest.raises(T.NonFiniteLossError, match=r"step 5: non-finite loss term 'vel' = nan") as e:
        T.train(tiny(steps=10, val_every=100), data, tmp_path, progress=False, cache_dir=feats)
    assert "last checkpoint" in str(e.value) and "is intact" in str(e.value)
    assert T.load_checkpoint(tmp_path)["step"] == 3
    assert logged_steps(tmp_path) == [1, 2, 3, 4]


# ---------------------------------------------------------------- DDP

WORKER = ("import sys, torch; torch.set_num_threads(1)\n"
          "from longdancediff.model import Config; from longdancediff.train import train\n"
          "train(Config.from_json(sys.argv[1]), sys.argv[2], sys.argv[3], progress=False, cache_dir=sys.argv[4], device='cpu')\n")


def test_ddp_two_processes_match_one(toy, tmp_path):
    """torchrun with 2 CPU processes (gloo) and global batch 8 computes what 1 process with batch 8 computes.
    Equal: the windows of every global batch, t, noise and music dropout of every example (drawn per step for the
    whole batch, sliced per rank), hence the losses. Dropout is off (its masks cannot match). What differs is
    float summation order (1e-5), and the attention *key* bias: its gradient is mathematically zero (softmax ignores
    a shift shared by all keys), so Adam turns float noise into steps; it does not change the function, which we
    compare on a fixed batch instead."""
    data, feats = toy
    cfg = tmp_path / "cfg.json"
    tiny(steps=6, cond_drop_prob=0.25, val_every=3).to_json(cfg)
    worker = tmp_path / "worker.py"; worker.write_text(WORKER)
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    one, two = tmp_path / "one", tmp_path / "two"
    subprocess.run([sys.executable, str(worker), str(cfg), str(data), str(one), str(feats)], check=True, env=env, timeout=300)
    res = subprocess.run([sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2",
                          str(worker), str(cfg), str(data), str(two), str(feats)], env=env, timeout=300,
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stderr[-3000:]
    a, b = T.load_checkpoint(one), T.load_checkpoint(two)
    assert a["step"] == b["step"] == 6 and b["world_size"] == 2 and a["world_size"] == 1
    d = a["config"].d_model
    for k, v in a["model"].items():
        w = b["model"][k]
        if k.endswith("attn.qkv.bias"): v, w = torch.cat([v[:d], v[2 * d:]]), torch.cat([w[:d], w[2 * d:]])
        torch.testing.assert_close(w, v, rtol=1e-4, atol=2e-5, msg=lambda m: f"{k}: {m}")
    for k, v in a["mi"].items(): torch.testing.assert_close(b["mi"][k], v, rtol=1e-4, atol=2e-5)
    la, lb = T.read_log(one), T.read_log(two)
    assert [r["step"] for r in la] == [r["step"] for r in lb] == list(range(1, 7))   # rank 0 logs once per step
    for ra, rb in zip(la, lb):
        for k in ("loss", "recon", "mi", "val_loss"):
            if k in ra: assert rb[k] == pytest.approx(ra[k], rel=1e-4, abs=1e-5), (ra["step"], k)   # mi is ~0 here
    ma, _, _ = T.load_model(one, ema=False); mb, c, _ = T.load_model(two, ema=False)
    g = torch.Generator().manual_seed(0)
    args = (torch.randn(4, c.music_len, c.music_dim, generator=g), torch.randn(4, c.past_len, 295, generator=g),
            torch.randn(4, c.future_len, 295, generator=g), torch.tensor([0, 10, 50, c.T - 1]))
    with torch.no_grad(): torch.testing.assert_close(mb(*args), ma(*args), rtol=1e-4, atol=1e-4)


# ---------------------------------------------------------------- batches

def test_epoch_batches_cover_the_epoch_without_repeats():
    c = tiny(batch_size=8)
    batches = T.epoch_batches(70, c, epoch=0)
    flat = [i for b in batches for i in b]
    assert len(batches) == 8 and len(set(flat)) == 64 and all(len(b) == 8 for b in batches)
    assert T.epoch_batches(70, c, epoch=0) == batches and T.epoch_batches(70, c, epoch=1) != batches


def test_too_little_data_is_a_clear_error(toy, tmp_path):
    data, feats = toy
    with pytest.raises(ValueError, match="fewer than one batch"):
        T.train(tiny(batch_size=4096), data, tmp_path, progress=False, cache_dir=feats)


def test_missing_data_dir(tmp_path):
    with pytest.raises(FileNotFoundError, match="no such dataset directory"):
        T.train(tiny(), tmp_path / "nothing", tmp_path / "out", progress=False)
