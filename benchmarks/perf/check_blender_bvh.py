#!/usr/bin/env python
"""Check that our BVH export opens in Blender: import headless, compare frame count, joint names,
frame rate and the posed joint positions with the dance that was exported.

Needs the `blender` executable (Debian: `apt-get install blender`; 3.4.1 was checked). Too slow for
CI (Blender starts in 5-30 s), so it is a script, not a test. Debian's blender 3.4.1 runs on Python 3.11,
where its BVH importer's open(..., 'rU') fails; the script patches that one call inside Blender. Exits 0 on success, 1 on a mismatch,
0 with SKIP when there is no blender.

    python benchmarks/perf/check_blender_bvh.py --quick        # 2 s dance, ZXY channels
    python benchmarks/perf/check_blender_bvh.py --order XYZ --seconds 10
"""
import argparse, json, math, shutil, subprocess, sys, tempfile, time
from pathlib import Path

import numpy as np

from longdancediff import viz
from longdancediff.bvh import write_bvh
from longdancediff.skeleton import JOINT_NAMES

BLENDER_SCRIPT = r"""
import bpy, json, sys
path, frames = sys.argv[sys.argv.index("--") + 1], json.loads(sys.argv[sys.argv.index("--") + 2])
bpy.ops.wm.read_factory_settings(use_empty=True)
# Blender 3.4's BVH importer opens the file with mode 'rU', which Python 3.11 (Debian's blender uses the
# system Python) rejects; drop the obsolete 'U' so that the stock importer runs unchanged otherwise.
import builtins
_open = builtins.open
builtins.open = lambda f, mode="r", *a, **k: _open(f, mode.replace("U", ""), *a, **k)
bpy.ops.import_anim.bvh(filepath=path, global_scale=1.0, frame_start=1, use_fps_scale=False,
                        update_scene_fps=True, update_scene_duration=True, rotate_mode='NATIVE',
                        axis_forward='-Z', axis_up='Y')
obj = [o for o in bpy.context.scene.objects if o.type == 'ARMATURE'][0]
sc = bpy.context.scene
out = dict(bones=[b.name for b in obj.data.bones], frame_start=sc.frame_start, frame_end=sc.frame_end,
           fps=sc.render.fps / sc.render.fps_base, action_range=list(obj.animation_data.action.frame_range), heads={})
for f in frames:
    sc.frame_set(f)
    out["heads"][str(f)] = {pb.name: list(obj.matrix_world @ pb.head) for pb in obj.pose.bones}
print("LDDJSON:" + json.dumps(out))
"""


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="2 s dance")
    ap.add_argument("--seconds", type=float, default=6.0)
    ap.add_argument("--order", default="ZXY")
    ap.add_argument("--blender", default=shutil.which("blender"))
    args = ap.parse_args()
    if not args.blender:
        print("SUMMARY check_blender_bvh: SKIP (no blender executable)"); return 0
    seconds = 2.0 if args.quick else args.seconds
    d = viz.demo_dance(seconds, fps=60.0, seed=2)
    T = len(d["joints"])
    frames = sorted({1, T // 3, T // 2 + 1, T})
    with tempfile.TemporaryDirectory() as tmp:
        bvh = write_bvh(d, Path(tmp) / "dance.bvh", order=args.order)
        script = Path(tmp) / "import_bvh.py"; script.write_text(BLENDER_SCRIPT)
        t0 = time.perf_counter()
        r = subprocess.run([args.blender, "-b", "--factory-startup", "--python", str(script), "--", str(bvh), json.dumps(frames)],
                           capture_output=True, text=True, timeout=600)
        wall = time.perf_counter() - t0
    line = [l for l in r.stdout.splitlines() if l.startswith("LDDJSON:")]
    if r.returncode != 0 or not line:
        print(r.stdout[-2000:], r.stderr[-2000:]); print("SUMMARY check_blender_bvh: FAIL (blender did not import the file)"); return 1
    res = json.loads(line[0][len("LDDJSON:"):])
    # the animation's keyframe range (the importer only ever extends the scene, whose default end is 250)
    n_frames = int(round(res["action_range"][1] - res["action_range"][0])) + 1
    names_ok = sorted(res["bones"]) == sorted(JOINT_NAMES)
    # Blender's importer turns BVH's y-up into its z-up: (x, y, z)_blender = (x, -z, y)_bvh
    err = 0.0
    for f in frames:
        heads = res["heads"][str(f)]
        got = np.array([heads[n] for n in JOINT_NAMES])
        want = d["joints"][f - 1][:, [0, 2, 1]] * [1, -1, 1]
        err = max(err, float(np.abs(got - want).max()))
    ok = n_frames == T and names_ok and abs(res["fps"] - 60) < 1e-3 and err < 1e-4
    print(f"blender import of a {seconds:g} s BVH ({args.order}): {n_frames} frames (expected {T}), fps {res['fps']:g}, "
          f"action range {res['action_range']}, bone names {'match' if names_ok else 'DIFFER'}, "
          f"max joint error over frames {frames}: {err * 1000:.4f} mm; blender ran {wall:.1f} s")
    print(f"SUMMARY check_blender_bvh: {'PASS' if ok else 'FAIL'} ({n_frames}/{T} frames, names {'ok' if names_ok else 'differ'}, "
          f"positions within {err * 1000:.4f} mm)")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
