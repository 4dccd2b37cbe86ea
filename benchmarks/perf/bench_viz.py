#!/usr/bin/env python
"""Benchmark of longdancediff.viz, longdancediff.video and longdancediff.bvh: how long rendering and BVH export take.

Renders a procedural dance (60 fps) to mp4 with music muxed in, the same dance side by side with
itself, a GIF, and a BVH export + re-read. Prints frames per second and the real-time factor
(render wall time / dance duration; the aim is well under 10 for a 20 s dance).
Optionally: a matplotlib mplot3d baseline (redrawing 23 3D lines a frame) and the SMPL mesh path
with a synthetic model.

    python benchmarks/perf/bench_viz.py --quick          # 2 s dance
    python benchmarks/perf/bench_viz.py                  # 20 s dance, 640x480
    python benchmarks/perf/bench_viz.py --mplot3d 60 --mesh 1.0
"""
import argparse, tempfile, time
from pathlib import Path
import sys

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))   # benchmarks/: bench_common, the shared helpers
from bench_common import machine
from longdancediff import video, viz
from longdancediff.bvh import read_bvh, write_bvh


def click_track(path: Path, seconds: float, bpm: float = 120.0, sr: int = 22050):
    import soundfile as sf
    t = np.arange(int((seconds + 1) * sr)) / sr
    sf.write(path, (0.5 * np.sin(2 * np.pi * 1000 * t) * np.exp(-60 * (t % (60 / bpm)))).astype(np.float32), sr)


def timed(f):
    t0 = time.perf_counter(); r = f(); return r, time.perf_counter() - t0


def mplot3d_ms(joints: np.ndarray, n: int, size) -> float:
    "ms per frame for the naive approach: an mplot3d axes, 23 lines moved with set_data_3d, full redraw."
    from matplotlib.figure import Figure
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    fig = Figure(figsize=(size[0] / 100, size[1] / 100), dpi=100); canvas = FigureCanvasAgg(fig)
    ax = fig.add_subplot(projection="3d")
    lines = [ax.plot([0, 0], [0, 0], [0, 0])[0] for _ in viz.SKELETON_BONES]
    ax.set_xlim(-1.5, 1.5); ax.set_ylim(-1.5, 1.5); ax.set_zlim(0, 2)
    canvas.draw(); t0 = time.perf_counter()
    for i in range(n):
        J = joints[i % len(joints)]
        for l, (p, c) in zip(lines, viz.SKELETON_BONES):
            l.set_data_3d(J[[p, c], 0], J[[p, c], 2], J[[p, c], 1])
        canvas.draw(); np.asarray(canvas.buffer_rgba())
    return (time.perf_counter() - t0) / n * 1000


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="2 s dance")
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--size", default="640x480", help="pixels per panel, WxH")
    ap.add_argument("--mplot3d", type=int, default=0, metavar="N", help="also time N frames of the mplot3d baseline")
    ap.add_argument("--mesh", type=float, default=0.0, metavar="S", help="also render S seconds with a synthetic SMPL mesh")
    args = ap.parse_args()
    seconds = 2.0 if args.quick else args.seconds
    size = tuple(int(v) for v in args.size.lower().split("x"))
    d = viz.demo_dance(seconds, fps=60.0)
    T = len(d["joints"])
    print("machine:", machine())
    print(f"dance: {seconds:g} s, {T} frames at 60 fps; panel {size[0]}x{size[1]} px")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp); click_track(tmp / "click.wav", seconds)
        st = viz._Stage([viz.as_dance(d)], size=size)
        _, t_draw = timed(lambda: [st.draw(k) for k in range(T)])
        print(f"draw only      : {t_draw / T * 1000:6.2f} ms/frame")
        out, t_mp4 = timed(lambda: video.animate(d, music=tmp / "click.wav", out=tmp / "d.mp4", size=size, progress=False))
        rt = t_mp4 / seconds
        print(f"mp4 + music    : {t_mp4:6.2f} s  {T / t_mp4:6.1f} frames/s  {rt:5.2f} x real time  ({out.stat().st_size / 1e6:.2f} MB)")
        _, t_sbs = timed(lambda: video.side_by_side([d, d], music=tmp / "click.wav", out=tmp / "s.mp4", size=size, progress=False))
        print(f"side by side x2: {t_sbs:6.2f} s  {T / t_sbs:6.1f} frames/s  {t_sbs / seconds:5.2f} x real time")
        g, t_gif = timed(lambda: video.animate(d, out=tmp / "d.gif", size=(320, 240), progress=False))
        print(f"gif 320x240@20 : {t_gif:6.2f} s  ({g.stat().st_size / 1e6:.2f} MB)")
        b, t_bvh = timed(lambda: write_bvh(d, tmp / "d.bvh"))
        back, t_read = timed(lambda: read_bvh(b))
        err = float(np.abs(back["joints"] - d["joints"]).max())
        print(f"bvh            : write {t_bvh:5.2f} s, read {t_read:5.2f} s, {b.stat().st_size / 1e6:.2f} MB, round-trip max error {err * 1000:.4f} mm")
        if args.mplot3d:
            ms = mplot3d_ms(d["joints"], args.mplot3d, size)
            print(f"mplot3d naive  : {ms:6.2f} ms/frame draw (ours {t_draw / T * 1000:.2f})")
        if args.mesh:
            from longdancediff.skeleton import write_synthetic_smpl
            write_synthetic_smpl(tmp / "smpl")
            n = int(args.mesh * 60)
            short = {k: (v[:n] if isinstance(v, np.ndarray) else v) for k, v in d.items()}
            _, t_mesh = timed(lambda: video.animate(short, out=tmp / "m.mp4", size=size, smpl_dir=tmp / "smpl", progress=False))
            print(f"mesh (13776 tris): {t_mesh / n * 1000:6.1f} ms/frame, {t_mesh / args.mesh:5.2f} x real time")
    print(f"SUMMARY bench_viz: {seconds:g} s dance at 60 fps, {size[0]}x{size[1]} -> mp4 with music in {t_mp4:.1f} s "
          f"({T / t_mp4:.0f} frames/s, {rt:.2f}x real time; target < 10x), side-by-side x2 {t_sbs / seconds:.2f}x, "
          f"BVH round trip {err * 1000:.4f} mm")


if __name__ == "__main__":
    main()
