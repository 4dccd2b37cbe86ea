"""Training-loop tests: checkpoints, resuming after a kill, NaN handling, and 2-process DDP (gloo) vs one process."""
import json, math, os, pickle, re, shutil, signal, subprocess, sys, time, zipfile
from pathlib import Path

import pytest
import torch

from longdancediff import train as T
from longdancediff.toy import toy_data_dir
from longdancediff import model as M
from longdancediff.model import Config

torch.set_num_threads(1)

# A very small network on the toy windows: each step takes a few tens of milliseconds.
# The perceptual weights are pinned at 1: with the presets' 0.01 the MI heads' gradients in these 6 tiny steps are
# close to float noise, and Adam (which divides by the gradient's own size) turns summation-order noise into steps,
# so 1 and 2 processes would differ for a reason that has nothing to do with DDP (as for the attention key bias).
TINY = dict(d_model=32, n_layers=1, ff_dim=64, batch_size=8, log_every=1, val_every=4, ckpt_every=3,
            dropout=0.0, warmup_steps=2, ema_decay=0.9, lambda_vel=1.0, lambda_contact=1.0)


def tiny(**kw) -> Config:
    return Config.from_preset("toy", **{**TINY, **kw})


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
    threads = torch.get_num_threads()
    torch.set_num_threads(1)             # as the processes it is compared with: summation order depends on the threads
    try: res = T.train(tiny(steps=30), data, out, progress=False, cache_dir=feats)
    finally: torch.set_num_threads(threads)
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
    with pytest.raises(ValueError, match="junk.pt: not a checkpoint: not a zip archive"): T.load_checkpoint(tmp_path / "junk.pt")
    torch.save({"hello": torch.zeros(1)}, tmp_path / "other.pt")
    with pytest.raises(ValueError, match="not a longdancediff checkpoint"): T.load_checkpoint(tmp_path / "other.pt")


class _Evil:
    def __reduce__(self): return (os.system, ("echo pwned > /dev/null",))


def test_load_checkpoint_refuses_code(tmp_path):
    "A crafted checkpoint that would run code under plain pickle is refused by weights_only loading."
    torch.save({"format": T.CHECKPOINT_FORMAT, "version": 1, "model": _Evil()}, tmp_path / "evil.pt")
    with pytest.raises(ValueError, match=r"evil.pt: refused: .*posix.system") as e: T.load_checkpoint(tmp_path / "evil.pt")
    assert "\n" not in str(e.value)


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


def resumes_exactly(c: Config, data, feats, tmp_path) -> list:
    """Train `c` whole and again stopped after 7 steps and resumed; assert both end in the same state with the same
    logged losses, and return them."""
    T.train(c, data, tmp_path / "full", progress=False, cache_dir=feats)
    T.train(c, data, tmp_path / "part", progress=False, cache_dir=feats, stop_after=7)
    T.train(c, data, tmp_path / "part", resume=True, progress=False, cache_dir=feats)
    a, b = T.load_checkpoint(tmp_path / "part"), T.load_checkpoint(tmp_path / "full")
    for k in ("model", "ema", "mi"): assert states_equal(a[k], b[k]), k
    losses = [r["loss"] for r in T.read_log(tmp_path / "full")]
    assert [r["loss"] for r in T.read_log(tmp_path / "part")] == losses
    return losses


def test_phase_jitter_is_train_only_and_resumes_exactly(toy, reference, tmp_path):
    data, feats = toy
    c = tiny(steps=12, phase_jitter=3.0)
    tr, val, _ = T.build_datasets(c, data, cache_dir=feats)
    assert tr.phase_jitter == 3.0 and val.phase_jitter == 0.0 and tr.jitter_seed == c.seed
    losses = resumes_exactly(c, data, feats, tmp_path)
    assert losses != [r["loss"] for r in T.read_log(reference[0])][:12]   # the jitter changed what was trained on


def test_past_noise_trains_on_a_blurred_past_and_resumes_exactly(toy, reference, tmp_path):
    data, feats = toy
    c = tiny(steps=12, past_noise=0.5)
    losses = resumes_exactly(c, data, feats, tmp_path)
    assert losses[0] != T.read_log(reference[0])[0]["loss"]          # the denoiser saw another past


def test_past_damp_trains_on_a_slowed_past_and_resumes_exactly(toy, reference, tmp_path):
    data, feats = toy
    c = tiny(steps=12, past_damp=0.5)
    losses = resumes_exactly(c, data, feats, tmp_path)
    assert losses[0] != T.read_log(reference[0])[0]["loss"]          # the denoiser saw another past


def test_own_past_trains_on_the_models_own_pasts_and_resumes_exactly(toy, reference, tmp_path):
    "The curriculum (own_past=1: every step): the run differs from the plain one, and a resumed run equals an uninterrupted one."
    data, feats = toy
    c = tiny(steps=12, own_past=1.0, own_past_steps=2)
    losses = resumes_exactly(c, data, feats, tmp_path)
    assert losses[0] != T.read_log(reference[0])[0]["loss"]          # the denoiser saw its own pasts


@pytest.mark.parametrize("lever", ["past_noise", "past_damp"])
def test_the_changed_past_reaches_the_denoiser_not_the_mi_term(lever):
    c = tiny(**{lever: 0.5})
    obj = T.TrainObjective(c).eval()
    seen = {}
    obj.model.register_forward_pre_hook(lambda m, args: seen.__setitem__("model", args[1].clone()))
    obj.mi.register_forward_pre_hook(lambda m, args: seen.__setitem__("mi", args[0].clone()))
    g = torch.Generator().manual_seed(0)
    music, past = torch.randn(4, c.music_len, c.music_dim, generator=g), torch.randn(4, c.past_len, c.motion_dim, generator=g)
    future = torch.randn(4, c.future_len, c.motion_dim, generator=g)
    dr = T.step_draws(c, 1, 4)
    assert set(k for k in dr if k.startswith("past_")) == {lever}
    obj(music, past, future, dr["t"], dr["noise"], dr["music_mask"], past_seen=T.seen_past(past, dr))
    assert torch.equal(seen["mi"], past)
    assert not torch.equal(seen["model"], past)
    assert torch.allclose(seen["model"][:, -1, :150], past[:, -1, :150])   # rotations and root of the last frame stay
    if lever == "past_noise": assert torch.equal(seen["model"], past + dr["past_noise"])
    else: assert torch.equal(seen["model"], T.damp_past(past, dr["past_damp"]))


def test_kl_form_trains_its_head_checkpoints_and_resumes_exactly(toy, tmp_path):
    "mi_form='kl': the genre head is trained (logged mi_ce), stored under 'mi', and a resumed run equals an uninterrupted one."
    data, feats = toy
    c = tiny(steps=12, mi_form="kl", lambda_mi=1.0)
    T.train(c, data, tmp_path / "full", progress=False, cache_dir=feats)
    T.train(c, data, tmp_path / "part", progress=False, cache_dir=feats, stop_after=7)
    assert T.load_checkpoint(tmp_path / "part")["step"] == 6
    T.train(c, data, tmp_path / "part", resume=True, progress=False, cache_dir=feats)
    a, b = T.load_checkpoint(tmp_path / "part"), T.load_checkpoint(tmp_path / "full")
    for k in ("model", "ema", "mi"): assert states_equal(a[k], b[k]), k
    assert [g["name"] for g in a["optimizer"]["param_groups"]] == ["model", "mi"]
    log = T.read_log(tmp_path / "full")
    assert [r["loss"] for r in T.read_log(tmp_path / "part")] == [r["loss"] for r in log]
    assert all("mi_ce" in r and -math.log(10) <= r["mi"] <= 0 for r in log) and "val_mi_ce" in log[-1]
    torch.manual_seed(c.seed)
    init = T.TrainObjective(c).mi.state_dict()
    assert set(a["mi"]) == set(init) and not states_equal(a["mi"], init)          # the head was trained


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


def test_resume_refuses_steps_at_or_below_the_checkpoint(toy, reference):
    "A resume that would not go further is refused, naming both numbers, and nothing in the run changes."
    data, feats = toy
    out, _ = reference
    before = {p.name: (p.stat().st_mtime_ns, p.read_bytes()) for p in out.iterdir()}
    for steps in (30, 20):
        with pytest.raises(ValueError, match=rf"steps={steps}: the checkpoint is already at step 30"):
            T.train(tiny(steps=steps), data, out, resume=True, progress=False, cache_dir=feats)
    assert {p.name: (p.stat().st_mtime_ns, p.read_bytes()) for p in out.iterdir()} == before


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


@pytest.mark.parametrize("mi_form", ["code", "kl"])
def test_ddp_two_processes_match_one(toy, tmp_path, mi_form):
    """torchrun with 2 CPU processes (gloo) and global batch 8 computes what 1 process with batch 8 computes.
    Equal: the windows of every global batch, t, noise and music dropout of every example (drawn per step for the
    whole batch, sliced per rank), hence the losses. Dropout is off (its masks cannot match). What differs is
    float summation order (1e-5), and the attention *key* bias: its gradient is mathematically zero (softmax ignores
    a shift shared by all keys), so Adam turns float noise into steps; it does not change the function, which we
    compare on a fixed batch instead. With mi_form='kl' the genre head's cross-entropy and the KL term are means over
    each process's part of the batch, which the gradient averaging makes the global batch's."""
    data, feats = toy
    cfg = tmp_path / "cfg.json"
    tiny(steps=6, cond_drop_prob=0.25, val_every=3, mi_form=mi_form).to_json(cfg)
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
        for k in ("loss", "recon", "mi", "mi_ce", "val_loss", "val_mi_ce"):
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


# ---------------------------------------------------------------- hostile input


def run_copy(reference, tmp_path) -> Path:
    "A copy of the finished 30-step reference run, to resume or damage without touching the shared one."
    out = tmp_path / "run"
    shutil.copytree(reference[0], out)
    return out


def one_line_error(exc_type, fn, match):
    with pytest.raises(exc_type, match=match) as e: fn()
    assert "\n" not in str(e.value), str(e.value)
    return str(e.value)


def raw_checkpoint(run_dir) -> dict:
    return torch.load(Path(run_dir) / "checkpoint.pt", weights_only=True)


def test_checkpoint_records_the_data_fingerprint(toy, reference):
    data, feats = toy
    ck = T.load_checkpoint(reference[0])
    tr, val, _ = T.build_datasets(tiny(), data, cache_dir=feats)
    assert ck["data"] == T.data_fingerprint(tr, val)
    assert [r[0] for r in ck["data"]["train"]] == sorted(s.name for s in tr.sequences)
    assert all(r[1] > 0 and r[2] > 0 for r in ck["data"]["train"] + ck["data"]["val"])


def test_resume_refuses_other_data_unless_allowed(toy, reference, tmp_path):
    data, feats = toy
    out = run_copy(reference, tmp_path)
    other = tmp_path / "other"; shutil.copytree(data, other)
    split = other / "splits" / "crossmodal_train.txt"
    names = split.read_text().split()
    split.write_text("\n".join(names[1:]) + "\n")
    before = (out / "checkpoint.pt").read_bytes(), (out / "config.json").read_text(), (out / "log.jsonl").read_text()
    trained_on = [r[0] for r in T.load_checkpoint(out)["data"]["train"]]
    msg = one_line_error(ValueError, lambda: T.train(tiny(steps=32), other, out, resume=True, progress=False, cache_dir=feats),
                         r"not the data the run in .* was trained on")
    assert f"1 train sequence(s) missing (first: {names[0]})" in msg
    assert "allow_new_data=True (--allow-new-data)" in msg
    assert ((out / "checkpoint.pt").read_bytes(), (out / "config.json").read_text(), (out / "log.jsonl").read_text()) == before
    with pytest.warns(UserWarning, match="continuing with the run's normalization statistics"):
        res = T.train(tiny(steps=32), other, out, resume=True, progress=False, cache_dir=feats, allow_new_data=True)
    assert res.step == 32 and [r[0] for r in T.load_checkpoint(out)["data"]["train"]] == [n for n in trained_on if n != names[0]]


def test_resume_refuses_same_files_with_other_statistics(toy, reference, tmp_path):
    "Same names and sizes (the fingerprint agrees) but other frames: the refitted statistics catch it."
    data, feats = toy
    out = run_copy(reference, tmp_path)
    ck = T.load_checkpoint(out)
    tr, val, _ = T.build_datasets(tiny(), data, ck["normalizer"], cache_dir=feats)
    tr.motions[0] = tr.motions[0] * 1.5
    one_line_error(ValueError, lambda: T.train(tiny(steps=31), data, out, resume=True, progress=False,
                                               datasets=(tr, val, ck["normalizer"])),
                   r"statistics differ from the run's normalizer.*--allow-new-data")


def test_old_checkpoint_without_fingerprint_resumes_with_a_warning(toy, reference, tmp_path):
    data, feats = toy
    out = run_copy(reference, tmp_path)
    raw = raw_checkpoint(out); del raw["data"]; torch.save(raw, out / "checkpoint.pt")
    with pytest.warns(UserWarning, match="records no data fingerprint"):
        res = T.train(tiny(steps=31), data, out, resume=True, progress=False, cache_dir=feats)
    assert res.step == 31 and T.load_checkpoint(out)["data"] is not None


def test_stale_temporary_files_are_removed_at_the_start(toy, tmp_path):
    data, feats = toy
    dead = subprocess.Popen([sys.executable, "-c", "pass"]); dead.wait()
    out = tmp_path / "run"; out.mkdir()
    stale = [out / f".ldd-{dead.pid}-abcdef.tmp.pt", out / f".checkpoint.pt.tmp-{dead.pid}"]
    mine = out / f".ldd-{os.getpid()}-abcdef.tmp.pt"               # a live writer's file stays
    for p in stale + [mine]: p.write_bytes(b"half")
    T.train(tiny(steps=3), data, out, progress=False, cache_dir=feats)
    assert not any(p.exists() for p in stale) and mine.exists()
    assert sorted(p.name for p in out.iterdir() if not p.name.startswith(".")) == ["checkpoint.pt", "config.json", "log.jsonl"]


def test_non_finite_state_is_never_saved(toy, tmp_path, monkeypatch):
    "The loss stays finite but the EMA weights go NaN: the run stops at the checkpoint step and writes no checkpoint."
    data, feats = toy
    real = T.EMA.update
    def poisoned(self, module, step):
        real(self, module, step)
        if step == 1: next(iter(self.shadow.values())).fill_(float("nan"))
    monkeypatch.setattr(T.EMA, "update", poisoned)
    msg = one_line_error(T.NonFiniteLossError, lambda: T.train(tiny(steps=6), data, tmp_path, progress=False, cache_dir=feats),
                         r"step 3: non-finite values in ema\.")
    assert "no checkpoint was written" in msg and isinstance(T.NonFiniteLossError(""), ValueError)
    assert not (tmp_path / "checkpoint.pt").exists()
    with pytest.raises(ValueError, match="refusing to write a checkpoint with non-finite values in w"):
        T.save_checkpoint(tmp_path / "c.pt", {"w": torch.tensor([1.0, float("inf")])})
    assert not (tmp_path / "c.pt").exists() and not [p for p in tmp_path.iterdir() if p.name.startswith(".ldd-")]


def _bypass(config: Config, **kw) -> Config:
    "A config with fields set past its own validation (as a hand-edited or older checkpoint could hold)."
    for k, v in kw.items(): object.__setattr__(config, k, v)
    return config


@pytest.mark.parametrize("field,value,match", [("grad_clip", -1.0, r"grad_clip must be a finite number in \[0, inf\], got -1.0 \(0 turns clipping off\)"),
                                               ("lr", float("nan"), "lr must be"), ("lambda_mi", float("inf"), "lambda_mi must be"),
                                               ("weight_decay", -0.1, "weight_decay must be")])
def test_bad_training_numbers_are_refused_before_work(toy, tmp_path, field, value, match):
    data, feats = toy
    one_line_error(ValueError, lambda: T.train(_bypass(tiny(steps=3), **{field: value}), data, tmp_path / "run",
                                               progress=False, cache_dir=feats), match)
    assert not (tmp_path / "run").exists()


def test_unusable_devices(toy, tmp_path):
    data, feats = toy
    one_line_error(ValueError, lambda: T.pick_device("cuda:99"), r"device 'cuda:99' is not available here \(")
    one_line_error(ValueError, lambda: T.pick_device("warp-drive"), "device 'warp-drive' is not a device name")
    one_line_error(ValueError, lambda: T.pick_device("meta"), "device 'meta' cannot train here")
    with pytest.raises(TypeError, match="device must be"): T.pick_device(3)
    assert T.pick_device("cpu") == torch.device("cpu")
    if not torch.cuda.is_available():
        one_line_error(ValueError, lambda: T.train(tiny(steps=3), data, tmp_path / "run", device="cuda", progress=False,
                                                   cache_dir=feats), r"device 'cuda' is not available here \(")
        assert not (tmp_path / "run").exists()


def test_load_checkpoint_refuses_non_checkpoints(tmp_path):
    cases = {"empty.pt": b"", "noise.pt": os.urandom(4096)}
    for name, content in cases.items(): (tmp_path / name).write_bytes(content)
    one_line_error(ValueError, lambda: T.load_checkpoint(tmp_path / "empty.pt"), "empty.pt: empty file, not a checkpoint")
    one_line_error(ValueError, lambda: T.load_checkpoint(tmp_path / "noise.pt"), "noise.pt: not a checkpoint")
    with zipfile.ZipFile(tmp_path / "zip.pt", "w") as z: z.writestr("archive/other.txt", "hello")
    one_line_error(ValueError, lambda: T.load_checkpoint(tmp_path / "zip.pt"), "zip.pt: not a checkpoint: a zip archive without the data.pkl")
    (tmp_path / "pickle.pt").write_bytes(pickle.dumps({"format": T.CHECKPOINT_FORMAT}))
    one_line_error(ValueError, lambda: T.load_checkpoint(tmp_path / "pickle.pt"), "pickle.pt: not a checkpoint")
    one_line_error(IsADirectoryError, lambda: T.load_checkpoint(tmp_path), "is a directory without a checkpoint.pt")
    (tmp_path / "d" / "checkpoint.pt").mkdir(parents=True)
    one_line_error(IsADirectoryError, lambda: T.load_checkpoint(tmp_path / "d"), "is a directory, not a checkpoint file")


def test_load_checkpoint_refuses_compressed_and_torn_archives(reference, tmp_path):
    src = reference[0] / "checkpoint.pt"
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(tmp_path / "deflated.pt", "w", zipfile.ZIP_DEFLATED) as zout:
        for info in zin.infolist(): zout.writestr(info.filename, zin.read(info))
    one_line_error(ValueError, lambda: T.load_checkpoint(tmp_path / "deflated.pt"), "deflated.pt: not a checkpoint: it has compressed members")
    (tmp_path / "half.pt").write_bytes(src.read_bytes()[: src.stat().st_size // 2])
    one_line_error(ValueError, lambda: T.load_checkpoint(tmp_path / "half.pt"), "half.pt: not a checkpoint")


def test_load_checkpoint_checks_contents(reference, tmp_path):
    out = reference[0]
    def saved(name, edit):
        raw = raw_checkpoint(out); edit(raw); torch.save(raw, tmp_path / name); return tmp_path / name
    def nan_weight(raw): k = next(iter(raw["model"])); raw["model"][k] = raw["model"][k].clone().fill_(float("nan"))
    one_line_error(ValueError, lambda: T.load_checkpoint(saved("nan.pt", nan_weight)), r"nan.pt: refused: non-finite values in model\.")
    def nan_adam(raw): s = next(iter(raw["optimizer"]["state"].values())); s["exp_avg"] = s["exp_avg"] * float("inf")
    one_line_error(ValueError, lambda: T.load_checkpoint(saved("adam.pt", nan_adam)), r"refused: non-finite values in optimizer\.state\.")
    def wider(raw): raw["config"]["d_model"], raw["config"]["ff_dim"] = 64, 128
    one_line_error(ValueError, lambda: T.load_model(saved("wide.pt", wider)),
                         r"wide.pt: weights do not fit the config: first mismatch null_music: checkpoint \(32,\) vs model \(64,\)$")
    def missing(raw): raw["model"].pop(next(iter(raw["model"])))
    one_line_error(ValueError, lambda: T.load_checkpoint(saved("missing.pt", missing)), "weights do not fit the config: missing ")
    def extra(raw): raw["ema"]["surprise.weight"] = torch.zeros(2)
    one_line_error(ValueError, lambda: T.load_checkpoint(saved("extra.pt", extra)), "EMA weights do not fit the config: unexpected surprise.weight")
    def typo(raw): raw["config"]["d_modle"] = 32
    one_line_error(ValueError, lambda: T.load_checkpoint(saved("typo.pt", typo)), r"typo.pt: its config is not valid: .*d_modle")
    def huge(raw): raw["config"]["n_heads"] = 5
    one_line_error(ValueError, lambda: T.load_checkpoint(saved("heads.pt", huge)), "heads.pt: its config is not valid")
    def step(raw): raw["step"] = -4
    one_line_error(ValueError, lambda: T.load_checkpoint(saved("step.pt", step)), "step.pt: step must be an integer >= 0")
    def norm(raw): raw["normalizer"]["motion"]["mean"] = torch.zeros(7)
    one_line_error(ValueError, lambda: T.load_checkpoint(saved("norm.pt", norm)), "norm.pt: its normalizer")
    def fingerprint(raw): raw["data"] = {"sha256": 3}
    one_line_error(ValueError, lambda: T.load_checkpoint(saved("fp.pt", fingerprint)), "fp.pt: its data fingerprint is malformed")
    def model_kind(raw): raw["model"] = [1, 2]
    one_line_error(ValueError, lambda: T.load_checkpoint(saved("kind.pt", model_kind)), "kind.pt: model must be a dict of named tensors")


def test_resume_refuses_an_unfitting_optimizer_state(toy, reference, tmp_path):
    data, feats = toy
    out = run_copy(reference, tmp_path)
    raw = raw_checkpoint(out)
    s = next(iter(raw["optimizer"]["state"].values())); s["exp_avg"] = torch.zeros(3, 3)
    torch.save(raw, out / "checkpoint.pt")
    one_line_error(ValueError, lambda: T.train(tiny(steps=31), data, out, resume=True, progress=False, cache_dir=feats),
                   r"checkpoint.pt: the optimizer state does not fit the model")
    raw = raw_checkpoint(reference[0]); raw["optimizer"]["param_groups"][0]["eps"] = -1.0
    torch.save(raw, out / "checkpoint.pt")
    one_line_error(ValueError, lambda: T.train(tiny(steps=31), data, out, resume=True, progress=False, cache_dir=feats),
                   r"checkpoint.pt: optimizer group 0 eps must be a finite number")
    raw = raw_checkpoint(reference[0]); del raw["optimizer"]["param_groups"][0]["name"]
    torch.save(raw, out / "checkpoint.pt")
    one_line_error(ValueError, lambda: T.train(tiny(steps=31), data, out, resume=True, progress=False, cache_dir=feats),
                   r"checkpoint.pt: optimizer group 0 is named None, expected 'model'")


def test_malformed_logs(reference, tmp_path):
    text = (reference[0] / "log.jsonl").read_text()
    log = tmp_path / "log.jsonl"
    log.write_text(text + '{"step": 31, "loss": 0.')
    with pytest.warns(UserWarning, match=r"line 31: dropped an incomplete last line"):
        assert [r["step"] for r in T.read_log(log)] == list(range(1, 31))
    lines = text.splitlines()
    for bad, match in [("garbage", "line 3: not a JSON log line"), ("[1, 2]", "line 3: expected a JSON object, got list"),
                       ('{"step": "3"}', "line 3: step must be an integer >= 1, got '3'"),
                       ('{"step": 1}', "line 3: step 1 after step 2"),
                       ('{"step": 3, "loss": NaN}', "line 3: loss must be a finite number, got nan"),
                       ('{"step": 3, "loss": "low"}', "line 3: loss must be a finite number, got 'low'"),
                       ("[" * 100000, "line 3: not a JSON log line")]:
        log.write_text("\n".join(lines[:2] + [bad] + lines[3:]) + "\n")
        one_line_error(ValueError, lambda: T.read_log(log), rf"log.jsonl: {re.escape(match)}")
    log.write_bytes(b'{"step": 1}\n\xff\xfe\n')
    one_line_error(ValueError, lambda: T.read_log(log), "log.jsonl: not a training log: not UTF-8")
    (tmp_path / "r" / "log.jsonl").mkdir(parents=True)
    one_line_error(IsADirectoryError, lambda: T.read_log(tmp_path / "r"), "log.jsonl: is a directory")


def test_resume_repairs_a_torn_log_line_and_refuses_a_damaged_one(toy, reference, tmp_path):
    data, feats = toy
    out = run_copy(reference, tmp_path)
    with open(out / "log.jsonl", "a") as fh: fh.write('{"step": 31, "lo')
    with pytest.warns(UserWarning, match="dropped an incomplete last line"):
        T.train(tiny(steps=31), data, out, resume=True, progress=False, cache_dir=feats)
    assert logged_steps(out) == list(range(1, 32))
    lines = (out / "log.jsonl").read_text().splitlines()
    (out / "log.jsonl").write_text("\n".join(lines[:4] + ["}{"] + lines[4:]) + "\n")
    before = (out / "checkpoint.pt").read_bytes(), (out / "config.json").read_text()
    one_line_error(ValueError, lambda: T.train(tiny(steps=32), data, out, resume=True, progress=False, cache_dir=feats),
                   r"log.jsonl: line 5: not a JSON log line")
    assert ((out / "checkpoint.pt").read_bytes(), (out / "config.json").read_text()) == before


def test_paths_of_the_wrong_kind(toy, tmp_path):
    data, feats = toy
    f = tmp_path / "file"; f.write_text("x")
    one_line_error(NotADirectoryError, lambda: T.train(tiny(steps=3), f, tmp_path / "out", progress=False), "file: not a directory")
    one_line_error(NotADirectoryError, lambda: T.train(tiny(steps=3), data, f, progress=False, cache_dir=feats), "file: not a directory")
    (tmp_path / "run" / "checkpoint.pt").mkdir(parents=True)
    one_line_error(IsADirectoryError, lambda: T.train(tiny(steps=3), data, tmp_path / "run", resume=True, progress=False,
                                                      cache_dir=feats), "checkpoint.pt: is a directory")


def test_a_tensor_declaring_more_than_its_storage_is_refused_without_allocating(tmp_path):
    "A crafted data.pkl gives a 4-number tensor the size 10^9: memory-mapped loading refuses it instead of allocating 4 GB."
    torch.save({"w": torch.zeros(4)}, tmp_path / "small.pt")
    with zipfile.ZipFile(tmp_path / "small.pt") as z: members = {n: z.read(n) for n in z.namelist()}
    key = next(n for n in members if n.endswith("data.pkl"))
    pkl = members[key]; i = pkl.find(b"K\x04\x85")                    # the pickled size tuple (4,)
    assert i > 0
    members[key] = pkl[:i] + b"J" + (10 ** 9).to_bytes(4, "little") + b"\x85" + pkl[i + 3:]
    with zipfile.ZipFile(tmp_path / "huge.pt", "w", zipfile.ZIP_STORED) as z:
        for n, b in members.items(): z.writestr(n, b)
    t0 = time.perf_counter()
    one_line_error(ValueError, lambda: T.load_checkpoint(tmp_path / "huge.pt"), "huge.pt: not a readable checkpoint")
    assert time.perf_counter() - t0 < 5


# ---------------------------------------------------------------- reduced precision
def test_bf16_training_runs_close_to_fp32_and_keeps_fp32_weights(toy, tmp_path):
    data, feats = toy
    runs = {p: T.train(tiny(steps=4), data, tmp_path / p, progress=False, cache_dir=feats, precision=p)
            for p in ("fp32", "bf16")}
    first = {p: r.history[0] for p, r in runs.items()}
    # step 1 sees the same weights, batch and draws: only the denoiser's rounding differs (about three digits)
    assert first["bf16"]["recon"] == pytest.approx(first["fp32"]["recon"], rel=0.05)
    assert first["bf16"]["recon"] != first["fp32"]["recon"]                      # autocast really ran in bfloat16
    ck = T.load_checkpoint(tmp_path / "bf16")
    assert all(v.dtype == torch.float32 for v in ck["model"].values() if v.is_floating_point())
    assert all(math.isfinite(r["loss"]) for r in runs["bf16"].history)


def test_unknown_precision_is_refused_before_work(toy, tmp_path):
    data, feats = toy
    with pytest.raises(ValueError, match="precision must be one of"):
        T.train(tiny(steps=2), data, tmp_path / "x", progress=False, cache_dir=feats, precision="fp16")
    assert not (tmp_path / "x").exists()


# ---------------------------------------------------------------- the named steps of a run
def test_the_steps_by_hand_equal_train(toy, tmp_path):
    "start_run, run_batches, train_step, RunLog, checkpoint_step and end_run, driven by hand, are what train() does."
    data, feats = toy
    c = tiny(steps=4, ckpt_every=2)
    run = T.start_run(c, data, tmp_path / "hand", progress=False, cache_dir=feats)
    assert (run.start, run.end, run.info.world_size, run.device.type) == (0, 4, 1, "cpu")
    with T.RunLog(run, progress=False) as log:
        for step, epoch, batch in T.run_batches(run):
            terms, gn = T.train_step(run, step, batch)
            log.record(step, epoch, terms, gn)
            T.checkpoint_step(run, step + 1)
    res = T.end_run(run, log)
    ref = T.train(c, data, tmp_path / "train", progress=False, cache_dir=feats)
    assert res.step == ref.step == 4 and not res.stopped
    assert [r["loss"] for r in res.history] == [r["loss"] for r in ref.history]
    assert states_equal(T.load_checkpoint(tmp_path / "hand")["model"], T.load_checkpoint(tmp_path / "train")["model"])


def pinned(settings: dict) -> bool:
    "Whether `settings` (float32_settings()) are the policy's: IEEE float32 everywhere, no cuDNN autotuning."
    if settings["cudnn.benchmark"]: return False
    rest = {k: v for k, v in settings.items() if k != "cudnn.benchmark"}
    if "cudnn.conv.fp32_precision" in rest: return set(rest.values()) == {"ieee"}
    return rest == {"float32_matmul_precision": "highest", "cudnn.allow_tf32": False}


def test_one_gpu_named_for_every_torchrun_process_is_refused(monkeypatch):
    "Two processes on one GPU would fail later inside NCCL; the device check says it first. A per-process single GPU is fine."
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    monkeypatch.setattr(torch.cuda, "device_count", lambda: 2)
    rank1 = T.DistInfo(rank=1, world_size=2, local_rank=1)
    one_line_error(ValueError, lambda: T.pick_device("cuda:0", rank1), r"device 'cuda:0' under torchrun: all 2 processes would use cuda:0")
    assert T.pick_device("cuda", rank1) == torch.device("cuda", 1) and T.pick_device(None, rank1) == torch.device("cuda", 1)
    assert T.pick_device("cuda:1", rank1) == torch.device("cuda", 1)
    assert T.pick_device("cuda:0", T.DistInfo()) == torch.device("cuda", 0)          # one process: any GPU it names
    monkeypatch.setattr(torch.cuda, "device_count", lambda: 1)                      # each process sees its own one GPU
    assert T.pick_device("cuda:0", rank1) == torch.device("cuda", 0)


def test_backend_policy_pins_float32_and_restores():
    "Set by a program in the older way (TF32 allowed, autotuning on): the policy holds inside, even through an error, and restores."
    b = torch.backends.cudnn
    before = torch.get_float32_matmul_precision(), b.allow_tf32, b.benchmark
    torch.set_float32_matmul_precision("high"); b.allow_tf32, b.benchmark = True, True
    try:
        outside = M.float32_settings()
        assert not pinned(outside)
        with pytest.raises(RuntimeError, match="inside"):
            with T.backend_policy():
                assert pinned(M.float32_settings())
                raise RuntimeError("inside")
        assert M.float32_settings() == outside
        assert (torch.get_float32_matmul_precision(), b.allow_tf32, b.benchmark) == ("high", True, True)
    finally:
        torch.set_float32_matmul_precision(before[0]); b.allow_tf32, b.benchmark = before[1], before[2]


@pytest.mark.skipif(not hasattr(torch.backends.cuda.matmul, "fp32_precision"), reason="this torch has no per-backend switches")
def test_backend_policy_after_a_program_used_the_per_backend_switches():
    "PyTorch's recommended way (torch >= 2.9) mixed with the older flags makes the older getters raise; the policy must not read them."
    m, conv = torch.backends.cuda.matmul, torch.backends.cudnn.conv
    before = m.fp32_precision, conv.fp32_precision
    m.fp32_precision, conv.fp32_precision = "tf32", "tf32"
    try:
        with T.backend_policy():
            assert pinned(M.float32_settings())
        assert (m.fp32_precision, conv.fp32_precision) == ("tf32", "tf32")
    finally:
        m.fp32_precision, conv.fp32_precision = before


def test_backend_policy_with_the_older_flags(monkeypatch):
    "On torch before 2.9 the policy sets the older flags; the same torch still takes them while they are not mixed."
    from longdancediff import speed as SP                 # where the policy lives (05_model re-exports it)
    switches = SP._float32_switches
    monkeypatch.setattr(SP, "_float32_switches", lambda: switches(per_backend=False))
    b = torch.backends.cudnn
    before = torch.get_float32_matmul_precision(), b.allow_tf32, b.benchmark
    with T.backend_policy():
        assert (torch.get_float32_matmul_precision(), b.allow_tf32, b.benchmark) == ("highest", False, False)
    assert (torch.get_float32_matmul_precision(), b.allow_tf32, b.benchmark) == before


def test_train_runs_under_the_backend_policy(toy, tmp_path, monkeypatch):
    data, feats = toy
    seen, real = [], T.train_step
    def spy(*a, **k):
        seen.append(pinned(M.float32_settings()))
        return real(*a, **k)
    monkeypatch.setattr(T, "train_step", spy)
    T.train(tiny(steps=2), data, tmp_path, progress=False, cache_dir=feats)
    assert seen == [True] * 2 and not pinned(M.float32_settings())


def test_checkpoint_names_are_also_reachable_from_train():
    "The names that moved to longdancediff.checkpoints still import from longdancediff.train."
    from longdancediff import checkpoints as C
    for name in ("RunNormalizer", "save_checkpoint", "load_checkpoint", "load_model", "expected_shapes", "check_fit",
                 "read_log", "plot_losses", "CHECKPOINT_NAME", "CHECKPOINT_FORMAT", "LOG_NAME"):
        assert getattr(T, name) is getattr(C, name), name
