"""Draw the overview figure used by the index page and the README: `python tools/draw_overview.py`."""
from pathlib import Path
import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
from matplotlib.patches import FancyBboxPatch


def box(ax, x, y, w, h, text, color, fs=9):
    ax.add_patch(FancyBboxPatch((x, y), w, h, boxstyle="round,pad=0.02", fc=color, ec="k", lw=1))
    ax.text(x + w / 2, y + h / 2, text, ha="center", va="center", fontsize=fs)


def arrow(ax, x0, y0, x1, y1):
    ax.annotate("", (x1, y1), (x0, y0), arrowprops=dict(arrowstyle="->", lw=1.2))


def main(out="nbs/images/overview.png"):
    fig, ax = plt.subplots(figsize=(10, 4.2))
    ax.set_xlim(0, 10); ax.set_ylim(0, 4.2); ax.axis("off")
    # the input sequence: 240 music frames, 120 past frames, 20 noised future frames
    box(ax, 0.2, 2.9, 4.8, 0.6, "music $m$: 240 frames (4 s), librosa features", "#cfe2f3")
    box(ax, 5.1, 2.9, 2.4, 0.6, "past dance $d_p$: 120 frames", "#d9ead3")
    box(ax, 7.6, 2.9, 1.2, 0.6, "$d_f^t$: 20\n(noised)", "#f4cccc", fs=8)
    box(ax, 0.2, 1.9, 4.8, 0.5, "music embedding", "#e8f0f8")
    box(ax, 5.1, 1.9, 3.7, 0.5, "shared Conv1d motion embedding (S)", "#eef5ea", fs=8)
    for x in (2.6, 6.3, 8.2):
        arrow(ax, x, 2.9, x, 2.4)
    box(ax, 0.2, 0.8, 8.6, 0.8, "Transformer blocks, timestep t embedded; in every block: full self-attention over\n"
        "all 380 tokens, then GTM (G) scales and shifts the 20 future tokens, then feed-forward", "#fff2cc", fs=8.5)
    # the global trajectory of the noised future drives the GTM of every block
    ax.annotate("", (8.75, 1.45), (8.75, 2.9), arrowprops=dict(arrowstyle="->", lw=1.2, color="C3",
                connectionstyle="arc3,rad=-0.5"))
    ax.text(9.15, 2.15, "root trajectory\nof $d_f^t$ -> GTM", fontsize=7.5, color="C3", va="center")
    arrow(ax, 4.5, 1.9, 4.5, 1.5)
    box(ax, 7.6, 0.1, 1.2, 0.5, "predicted\nclean $\\hat d_f$", "#f9cb9c", fs=8)
    arrow(ax, 8.2, 0.8, 8.2, 0.6)
    ax.text(9.0, 0.35, "losses: recon (eq. 3),\nperceptual (M), MI (I)", fontsize=8, va="center")
    ax.text(9.0, 3.2, "only the\nfuture is\nnoised (eq. 2)", fontsize=8, va="center")
    ax.annotate("append 20 frames, slide the windows, repeat", (5.2, 3.55), (8.2, 3.95), fontsize=8,
                arrowprops=dict(arrowstyle="->", connectionstyle="arc3,rad=0.3", lw=1), ha="center")
    fig.suptitle("LongDanceDiff: denoise the next 20 frames from music and the last 120 frames", fontsize=11)
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110, bbox_inches="tight")
    print("wrote", out)


if __name__ == "__main__":
    main()
