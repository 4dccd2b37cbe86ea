"""Draw the freezing figure of the index page and the README: a deterministic auto-regressive regressor against the
bundled demo model, 60 s of dance each, motion speed over time and the freezing rate of both.

    python tools/draw_freezing.py        # writes nbs/images/freezing_demo.png and prints the figures

The regressor is a ridge regression from the last past window of normalized motion to the next future chunk,
fitted in about a second on the toy dataset's training windows, then run chunk after chunk from a training past.
The demo model dances to the bundled demo track, looped to 60 s, with its own sampler settings.
"""
import sys
from pathlib import Path

import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from longdancediff.data import DanceWindows, MotionRep, toy_data_dir          # noqa: E402
from longdancediff.files import atomic_path                                   # noqa: E402
from longdancediff.metrics import freezing_rate                               # noqa: E402
from longdancediff.model import Config                                        # noqa: E402
from longdancediff.music import music_features                                # noqa: E402
from longdancediff.sampling import generate, load_dance_model                 # noqa: E402

SECONDS, FPS = 60, 60
ASSETS = ROOT / "longdancediff" / "assets"


def regressor_dance(seed: int = 0, ridge: float = 10.0) -> np.ndarray:
    "Joints `(SECONDS*FPS, 24, 3)` of a ridge-regression dancer rolled out chunk after chunk (deterministic)."
    c = Config.preset("toy")
    kw = dict(music_len=c.music_len, past_len=c.past_len, future_len=c.future_len, stride=c.stride,
              feature_set=c.feature_set, progress=False)
    w = DanceWindows(toy_data_dir(n=8, seconds=12, seed=0), "train", **kw)
    mnorm, _ = w.fit_normalizers()
    w = DanceWindows(toy_data_dir(n=8, seconds=12, seed=0), "train", motion_norm=mnorm, **kw)
    X = torch.stack([w[i]["past"] for i in range(len(w))]).flatten(1).double()          # (N, past_len * 295)
    Y = torch.stack([w[i]["future"] for i in range(len(w))]).flatten(1).double()        # (N, future_len * 295)
    A = torch.linalg.solve(X.T @ X + ridge * torch.eye(X.shape[1], dtype=X.dtype), X.T @ Y)
    past = w[int(torch.randint(len(w), (1,), generator=torch.Generator().manual_seed(seed)))]["past"].double()
    frames = [past]
    while sum(len(f) for f in frames) < SECONDS * FPS:
        nxt = (torch.cat(frames)[-c.past_len:].flatten()[None] @ A).reshape(c.future_len, -1)
        frames.append(nxt)
    x = mnorm.denormalize(torch.cat(frames)[: SECONDS * FPS].float())
    return MotionRep().part(x, "positions").reshape(-1, 24, 3).numpy()


def demo_dance(seed: int = 0) -> np.ndarray:
    "Joints `(SECONDS*FPS, 24, 3)` of the bundled demo model dancing to the demo track, looped to 60 s."
    model = load_dance_model(ASSETS / "demo.pt")
    f = music_features(ASSETS / "demo.ogg", feature_set=model.config.feature_set)
    n = SECONDS * FPS + model.config.music_len
    f = np.concatenate([f] * int(np.ceil(n / len(f))))[:n]
    return generate(model, f, seconds=SECONDS, seed=seed).joints


def speed(j: np.ndarray) -> np.ndarray:
    "Mean joint speed (m/s) per frame, smoothed over a quarter second, `(T-1,)`."
    s = np.linalg.norm(np.diff(j, axis=0), axis=-1).mean(-1) * FPS
    return np.convolve(s, np.ones(15) / 15, mode="same")


def main(out=ROOT / "nbs" / "images" / "freezing_demo.png"):
    torch.set_num_threads(1)
    dances = {"deterministic regressor": regressor_dance(), "bundled demo model": demo_dance()}
    fig, ax = plt.subplots(figsize=(9, 3))
    for (name, j), col in zip(dances.items(), ("C3", "C0")):
        rate = freezing_rate(j)
        print(f"{name}: freezing rate {100 * rate:.1f} % of 1-s windows, mean speed {speed(j).mean():.3f} m/s "
              f"(first 10 s {speed(j)[:600].mean():.3f}, last 10 s {speed(j)[-600:].mean():.3f})")
        ax.plot(np.arange(len(j) - 1) / FPS, speed(j), color=col, lw=1, label=f"{name}: freezing rate {100 * rate:.0f} %")
    ax.set_xlabel("time (s)"); ax.set_ylabel("mean joint speed (m/s)"); ax.set_ylim(bottom=0); ax.legend(fontsize=8)
    ax.set_title("60 s of auto-regressive dance (a single run, a demonstration)", fontsize=10)
    fig.tight_layout()
    with atomic_path(out) as tmp:
        fig.savefig(tmp, dpi=100, format="png")
    print("wrote", out)


if __name__ == "__main__":
    main()
