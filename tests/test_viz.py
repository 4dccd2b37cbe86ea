"""Rendering, players (longdancediff.viz) and videos (longdancediff.video): files, formats and failure cases. BVH: tests/test_bvh.py."""
import math
import subprocess
import warnings

import numpy as np
import pytest
import torch

from longdancediff import video, viz
from longdancediff.skeleton import JOINT_NAMES, forward_kinematics, write_synthetic_smpl

FPS = 60.0


@pytest.fixture(scope="module")
def dance():
    return viz.demo_dance(1.0, fps=FPS, seed=1)


@pytest.fixture(scope="module")
def wav(tmp_path_factory):
    sf = pytest.importorskip("soundfile")
    sr = 22050
    t = np.arange(int(3 * sr)) / sr
    click = (0.5 * np.sin(2 * np.pi * 1000 * t) * np.exp(-60 * (t % 0.5))).astype(np.float32)   # 120 BPM clicks
    p = tmp_path_factory.mktemp("music") / "click.wav"
    sf.write(p, click, sr)
    return p


def ffmpeg_info(path) -> str:
    return subprocess.run([video._ffmpeg(), "-i", str(path)], capture_output=True, text=True).stderr


def frame_count(path) -> int:
    import imageio_ffmpeg
    return imageio_ffmpeg.count_frames_and_secs(str(path))[0]



# ---------------------------------------------------------------- camera and figures

def test_camera_sees_left_hand_on_the_right_from_the_front():
    J = forward_kinematics(torch.zeros(24, 3))[0].numpy()
    L, R = JOINT_NAMES.index("left_wrist"), JOINT_NAMES.index("right_wrist")
    xy, _ = viz.Camera(azim=0, elev=0, dist=5).project(J, J[0])
    assert xy[L, 0] > 0 > xy[R, 0]
    xy, depth = viz.Camera(azim=90, elev=0, dist=5).project(J, J[0])     # from the body's left side
    assert depth[L] < depth[R]                                             # the left hand is nearer


def test_plot_pose_and_strip(dance):
    import matplotlib.pyplot as plt
    ax = viz.plot_pose(dance, 10)
    assert len(ax.collections) >= 3          # grid, shadow, bones
    with pytest.raises(ValueError, match="out of range"):
        viz.plot_pose(dance, 10_000)
    fig = viz.plot_strip([dance, dance["joints"]], n=3)
    assert len(fig.axes) == 6
    plt.close("all")


# ---------------------------------------------------------------- videos

def test_mp4_with_music_has_frames_audio_and_size(dance, wav, tmp_path):
    out = video.animate(dance, music=wav, out=tmp_path / "d.mp4", size=(160, 128), progress=False)
    assert out == tmp_path / "d.mp4"
    assert frame_count(out) == 60
    info = ffmpeg_info(out)
    assert "Audio: aac" in info and "160x128" in info and "60 fps" in info
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]   # no temporary files left


def test_music_as_array_and_offset(dance, tmp_path):
    sr = 16000
    audio = np.sin(2 * np.pi * 440 * np.arange(sr * 2) / sr).astype(np.float32)
    out = video.animate(dance, music=(audio, sr), music_offset=0.5, out=tmp_path / "a.mp4", size=(128, 128),
                      fps=30, progress=False)
    assert frame_count(out) == 30 and "Audio: aac" in ffmpeg_info(out)


def test_gif_frames_and_delays(dance, wav, tmp_path):
    from PIL import Image
    out = video.animate(dance, out=tmp_path / "d.gif", size=(128, 96), progress=False)
    with Image.open(out) as im:
        assert (im.n_frames, im.info["duration"], im.size) == (20, 50, (128, 96))   # 20 fps by default
    with pytest.warns(UserWarning) as rec:
        video.animate(dance, music=wav, out=tmp_path / "e.gif", fps=60, size=(64, 64), progress=False)
    msgs = " ".join(str(w.message) for w in rec)
    assert "25 fps" in msgs and "no sound" in msgs


def test_side_by_side_is_time_synchronised(dance, tmp_path):
    import imageio_ffmpeg
    slow = dict(joints=dance["joints"][::2], fps=30.0)            # the same dance on a 30 fps clock
    doubled = dict(joints=np.repeat(slow["joints"], 2, 0), fps=60.0)
    short = dict(joints=dance["joints"][:15], fps=60.0)           # 0.25 s: holds its last pose
    out = video.side_by_side([doubled, slow, short], out=tmp_path / "s.mp4", size=(128, 128), progress=False)
    assert frame_count(out) == 60
    gen = imageio_ffmpeg.read_frames(str(out)); meta = next(gen)
    assert meta["size"] == (384, 128)
    st = viz._Stage([viz.as_dance(x) for x in (doubled, slow, short)], size=(128, 128), time_label=False)
    assert st.index[59].tolist() == [59, 29, 14] and st.index[7].tolist() == [7, 3, 7]
    img = st.draw(41)
    assert np.array_equal(img[:, :128], img[:, 128:256])          # same pose at the same instant


def test_animate_rejects_bad_requests(dance, tmp_path):
    with pytest.raises(ValueError, match="unsupported output type '.avi'"):
        video.animate(dance, out=tmp_path / "d.avi")
    with pytest.raises(ValueError, match="2 titles for 1 dances"):
        video.animate(dance, out=tmp_path / "d.mp4", titles=["a", "b"])
    with pytest.raises(FileNotFoundError, match="no such music file"):
        video.animate(dance, music=tmp_path / "none.wav", out=tmp_path / "d.mp4")
    with pytest.raises(ValueError, match="beats=True needs music"):
        video.animate(dance, out=tmp_path / "d.mp4", beats=True)
    assert not list(tmp_path.iterdir())


def test_failed_mux_leaves_no_file(dance, tmp_path):
    bad = tmp_path / "bad.wav"; bad.write_bytes(b"this is not audio")
    with pytest.raises(ValueError, match="bad.wav: ffmpeg could not add the music"):
        video.animate(dance, music=bad, out=tmp_path / "d.mp4", size=(64, 64), progress=False)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.wav"]


def test_beats_from_music(wav):
    beats = video._beat_times(True, wav, 0.0)
    assert len(beats) >= 3
    np.testing.assert_allclose(np.median(np.diff(beats)), 0.5, atol=0.03)    # 120 BPM
    np.testing.assert_allclose(video._beat_times(True, wav, 0.25), beats - 0.25)


def test_follow_camera_renders(dance, tmp_path):
    far = viz.demo_dance(1.0, travel=6.0)
    out = video.animate(far, out=tmp_path / "f.gif", follow=True, size=(96, 96), fps=10, progress=False)
    assert out.exists()


# ---------------------------------------------------------------- mesh

def test_mesh_with_synthetic_smpl_and_fallback(dance, tmp_path, monkeypatch):
    model = tmp_path / "model"; write_synthetic_smpl(model)
    short = {k: (v[:4] if isinstance(v, np.ndarray) else v) for k, v in dance.items()}
    d = viz.as_dance(short)
    body = video._body_for(model)
    verts, faces = video._mesh_for(d, body)
    assert verts.shape == (4, 6890, 3) and faces.shape == (13776, 3)
    assert np.isfinite(verts).all()
    mesh = viz._Stage([d], size=(96, 96), meshes=[(verts, faces)]).draw(2).copy()
    stick = viz._Stage([d], size=(96, 96)).draw(2).copy()
    assert np.abs(mesh.astype(int) - stick).mean() > 1
    monkeypatch.setenv("LDD_SMPL_DIR", str(model))                   # found through the environment
    assert isinstance(video._body_for(None), video.SMPLBody)
    monkeypatch.setenv("LDD_SMPL_DIR", str(tmp_path / "nothing"))
    with pytest.warns(UserWarning, match="stick figure"):
        out = video.animate(short, out=tmp_path / "m.gif", size=(64, 64), progress=False)
    assert out.exists()
    monkeypatch.delenv("LDD_SMPL_DIR")
    with warnings.catch_warnings():
        warnings.simplefilter("error")                                 # no model named: stick figure, silently
        video.animate(short, out=tmp_path / "n.gif", size=(64, 64), progress=False)
    with pytest.warns(UserWarning, match="needs joint rotations"):
        video.animate(d["joints"], out=tmp_path / "j.gif", size=(64, 64), smpl_dir=model, progress=False)


# ---------------------------------------------------------------- players

def test_player_slider_redraws_and_has_a_still(dance):
    p = viz.player(dance, size=(96, 96))
    first = p._png
    p.show(30)
    assert p.value == 30 and p._png != first
    bundle = p._repr_mimebundle_()
    assert "image/png" in bundle and "text/plain" in bundle
    if p.widget is not None:
        assert "application/vnd.jupyter.widget-view+json" in bundle
        p.slider.value = 5
        assert p.value == 5 and p.caption.value == "0.08 s"


def test_denoise_player(dance):
    chunks = [dance["joints"][:20] + s * np.random.default_rng(0).standard_normal((20, 24, 3)).astype(np.float32)
              for s in (0.3, 0.1, 0.0)]
    p = viz.denoise_player(chunks, steps=[500, 250, 0], n_poses=4, past=dance["joints"][:10], size=(64, 80))
    assert p.stage.n_frames == 3 and p.value == 2 and len(p.stage.panels) == 5
    assert p.stage.labels[0] == "step 500 (1/3)"
    with pytest.raises(ValueError, match="same length"):
        viz.denoise_player([dance["joints"][:20], dance["joints"][:10]])
    with pytest.raises(ValueError, match="2 step labels for 3 chunks"):
        viz.denoise_player(chunks, steps=[1, 2])


# ---------------------------------------------------------------- render (the CLI's entry point)

def test_render_video_strip_and_bvh(dance, wav, tmp_path):
    a, b = tmp_path / "gt.npz", tmp_path / "gen.npz"
    np.savez(a, **{k: v for k, v in dance.items()}, music=np.str_(str(wav)))
    np.savez(b, **{k: v for k, v in dance.items()}, music=np.str_(""))
    v = video.render(a, out=tmp_path / "v.mp4", side_by_side=[b], fps=30, size=(96, 96), progress=False)
    info = ffmpeg_info(v)
    assert "Audio: aac" in info and "192x96" in info and frame_count(v) == 30   # stored music used
    v2 = video.render(b, music=wav, out=tmp_path / "v2.mp4", size=(64, 64), beats=True, progress=False)
    assert "Audio: aac" in ffmpeg_info(v2)
    v3 = video.render(b, out=tmp_path / "v3.mp4", size=(64, 64), progress=False)
    assert "Audio" not in ffmpeg_info(v3)
    png = video.render(a, out=tmp_path / "strip.png", side_by_side=[b], n=3)
    assert png.read_bytes()[:4] == b"\x89PNG"
    bvh = video.render(a, out=tmp_path / "a.bvh")
    np.testing.assert_allclose(viz.read_bvh(bvh)["joints"], dance["joints"], atol=1e-4)
    with pytest.raises(ValueError, match="holds one dance"):
        video.render(a, out=tmp_path / "x.bvh", side_by_side=[b])


def test_render_accepts_dance_objects_and_warns_on_missing_music(dance, tmp_path):
    class Obj:
        poses, trans, joints, fps, music = dance["poses"], dance["trans"], dance["joints"], FPS, str(tmp_path / "gone.wav")
    with pytest.warns(UserWarning, match="does not exist; rendering without sound"):
        out = video.render(Obj(), out=tmp_path / "o.mp4", size=(64, 64), progress=False)
    assert frame_count(out) == 60
    with pytest.raises(FileNotFoundError, match="no such dance file"):
        video.render(tmp_path / "none.npz", out=tmp_path / "x.mp4")



def test_camera_and_plot_options_are_checked(dance):
    for kw, name in ((dict(elev=np.nan), "elev"), (dict(elev=90), "elev"), (dict(azim=np.inf), "azim"),
                     (dict(dist=-1.0), "dist"), (dict(dist=np.nan), "dist")):
        with pytest.raises(ValueError, match=f"^{name} must be"):
            viz.Camera(**kw)
    assert viz.Camera(dist=math.inf).dist == math.inf
    with pytest.raises(ValueError, match="^n must be"):
        viz.plot_strip(dance, n=0)
    with pytest.raises(ValueError, match="^frame must be"):
        viz.plot_pose(dance, frame=1.5)
    with pytest.raises(ValueError, match=r"^size\[0\] must be"):
        viz.player(dance, size=(10**6, 100))
    with pytest.raises(ValueError, match="^beats"):
        video._beat_times([0.5, np.nan], None, 0.0)


def test_animate_options_checked_before_rendering(dance, tmp_path):
    out = tmp_path / "d.gif"
    for kw, name in ((dict(fps=np.nan), "fps"), (dict(fps=0), "fps"), (dict(quality=np.inf), "quality"),
                     (dict(music_offset=np.nan), "music_offset"), (dict(trail=-1), "trail"), (dict(ncols=0), "ncols")):
        with pytest.raises(ValueError, match=f"^{name} must be"):
            video.animate(dance, out=out, progress=False, **kw)
    with pytest.raises(ValueError, match="video frames, more than the limit"):
        video.animate({"joints": dance["joints"], "fps": 1e-3}, out=tmp_path / "d.mp4", fps=60, progress=False)
    assert list(tmp_path.iterdir()) == []


def test_writers_overwrite_only_when_asked(dance, tmp_path):
    gif = video.animate(dance, out=tmp_path / "d.gif", size=(64, 64), fps=5, progress=False)
    before = gif.read_bytes()
    with pytest.raises(FileExistsError, match="d.gif: already exists"):
        video.animate(dance, out=gif, size=(64, 64), fps=5, progress=False, overwrite=False)
    png = video.render(dance, out=tmp_path / "d.png", n=2)
    with pytest.raises(FileExistsError, match="d.png: already exists"):
        video.render(dance, out=png, n=2, overwrite=False)
    with pytest.raises(ValueError, match="unsupported output type '.txt'"):
        video.render(dance, out=tmp_path / "d.txt")
    import matplotlib.pyplot as plt
    with pytest.raises(FileExistsError):
        viz.save_figure(plt.figure(), png, overwrite=False)
    assert gif.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.gif", "d.png"]     # no temporaries left


def test_toy_dance_and_player_options_are_checked(dance):
    for kw, name in ((dict(seconds=np.nan), "seconds"), (dict(fps=np.inf), "fps"), (dict(bpm=0), "bpm"), (dict(travel=np.nan), "travel")):
        with pytest.raises(ValueError, match=f"^{name} must be"):
            viz.demo_dance(**kw)
    with pytest.raises(ValueError, match="^play_fps must be"):
        viz.player(dance, play_fps=np.nan)
    with pytest.raises(ValueError, match="^n_poses must be"):
        viz.denoise_player([dance["joints"][:4]], n_poses=0)
    with pytest.raises(ValueError, match=r"^panel_size\[0\] must be"):
        viz.plot_strip(dance, panel_size=(1e6, 2))
    with pytest.raises(ValueError, match=r"^figsize\[1\] must be"):
        viz.plot_pose(dance, figsize=(4, np.inf))


def test_motion_speed_is_the_mean_joint_speed(dance):
    J = np.zeros((5, 24, 3), np.float32); J[:, :, 0] = np.arange(5)[:, None] * 0.01       # every joint 1 cm a frame along x
    np.testing.assert_allclose(viz.motion_speed({"joints": J, "fps": 50}), 0.5, rtol=1e-6)   # 1 cm x 50 fps
    still = np.repeat(dance["joints"][:1], 10, 0)
    assert np.all(viz.motion_speed(still) == 0)
    v = viz.motion_speed(dance)
    assert v.shape == (len(dance["joints"]),) and v[0] == v[1] and v.min() >= 0
    with pytest.raises(ValueError, match="has no speed"):
        viz.motion_speed(dance["joints"][:1])


def test_strip_with_speed_traces_and_marks(dance):
    import matplotlib.pyplot as plt
    still = dict(joints=np.repeat(dance["joints"][:1], len(dance["joints"]), 0), fps=FPS)
    fig = viz.plot_strip([dance, still], n=4, speed=True, marks=[0.25, 0.5], titles=["moving", "still"])
    assert len(fig.axes) == 2 * 4 + 2                       # 4 poses per row, one trace under each row
    moving, frozen = fig.axes[4], fig.axes[9]               # the traces, after each row's poses
    trace = moving.lines[2].get_ydata()                     # two mark lines, then the speed, then the dots
    np.testing.assert_allclose(trace, viz.motion_speed(dance), rtol=1e-6)
    assert np.all(frozen.lines[2].get_ydata() == 0)
    assert moving.get_ylim() == frozen.get_ylim()           # one scale for all rows
    assert [l.get_xdata()[0] for l in moving.lines[:2]] == [0.25, 0.5]
    assert len(viz.plot_strip(dance, n=4).axes) == 4         # no traces unless asked
    plt.close("all")


def test_ground_paths_draw_each_joint_path_and_refuse_bad_names(dance):
    import matplotlib.pyplot as plt
    ax = viz.ground_paths([dance, dance["joints"] + [1, 0, 0]], labels=["a", "b"])
    j = JOINT_NAMES.index("right_foot")
    path, shifted = ax.lines[0], ax.lines[2]                 # line, dots, line, dots
    np.testing.assert_allclose(path.get_xdata(), dance["joints"][:, j, 0], rtol=1e-6)
    np.testing.assert_allclose(path.get_ydata(), dance["joints"][:, j, 2], rtol=1e-6)
    np.testing.assert_allclose(shifted.get_xdata(), dance["joints"][:, j, 0] + 1, rtol=1e-6)
    y = dance["joints"][:, j, 1]
    assert len(ax.lines[1].get_xdata()) == int((y - y.min() < 0.05).sum())    # dots where the foot is down
    with pytest.raises(ValueError, match="joint: expected one of the 24 joint names"):
        viz.ground_paths(dance, joint="right_paw")
    with pytest.raises(ValueError, match="labels: 1 for 2 dances"):
        viz.ground_paths([dance, dance], labels=["a"])
    with pytest.raises(ValueError, match="^near must be"):
        viz.ground_paths(dance, near=-1)
    plt.close("all")


def test_moved_video_names_still_resolve_from_viz():
    from longdancediff.viz import animate, render, side_by_side
    assert (animate, render, side_by_side) == (video.animate, video.render, video.side_by_side)
    with pytest.raises(AttributeError, match="no attribute 'nothing_here'"):
        viz.nothing_here
