"""The file helpers every module uses: atomic outputs, stale temporary files, checked numbers and bounded arrays."""
import os, subprocess, sys
import numpy as np
import pytest

from longdancediff.files import (atomic_path, atomic_paths, load_array, remove_stale_temps, temp_path, check_number,
                                 as_float_tensor, TMP_PREFIX)


def test_load_array_npz_bounds(tmp_path):
    "Archives: a declared size over the limit, a truncated member and an object member are refused before loading."
    import zipfile
    with zipfile.ZipFile(tmp_path / "bomb.npz", "w") as z:
        buf = __import__("io").BytesIO()
        np.lib.format.write_array_header_1_0(buf, {"descr": "<f8", "fortran_order": False, "shape": (10**10,)})
        z.writestr("joints.npy", buf.getvalue())
    with pytest.raises(ValueError, match="over the limit"):
        load_array(tmp_path / "bomb.npz")
    np.savez(tmp_path / "small.npz", joints=np.zeros((100, 24, 3)))
    with pytest.raises(ValueError, match="over the limit"):
        load_array(tmp_path / "small.npz", max_bytes=1000, text=True)
    with zipfile.ZipFile(tmp_path / "cut.npz", "w") as z:
        buf = __import__("io").BytesIO()
        np.lib.format.write_array_header_1_0(buf, {"descr": "<f8", "fortran_order": False, "shape": (1000,)})
        z.writestr("joints.npy", buf.getvalue() + b"\0" * 16)
    with pytest.raises(ValueError, match=r"cut.npz\[joints\]: truncated"):
        load_array(tmp_path / "cut.npz")
    np.savez(tmp_path / "obj.npz", x=np.array([{}], dtype=object))
    with pytest.raises(ValueError, match=r"obj.npz\[x\]: refused"):
        load_array(tmp_path / "obj.npz")


def test_killed_writer_leaves_a_temp_that_the_next_run_removes(tmp_path):
    "A writer killed with SIGKILL inside atomic_path leaves its temporary file; remove_stale_temps deletes it, the target never appears."
    code = ("import os, signal, sys; from longdancediff.files import atomic_path\n"
            "with atomic_path(sys.argv[1]) as t:\n    open(t, 'wb').write(b'half'); os.kill(os.getpid(), signal.SIGKILL)")
    r = subprocess.run([sys.executable, "-c", code, str(tmp_path / "ck.pt")])
    assert r.returncode == -9
    left = [p for p in tmp_path.iterdir()]
    assert len(left) == 1 and left[0].name.startswith(TMP_PREFIX) and not (tmp_path / "ck.pt").exists()
    assert remove_stale_temps(tmp_path) == left and not any(tmp_path.iterdir())


def test_atomic_paths_all_or_none(tmp_path):
    a, b = tmp_path / "x.npz", tmp_path / "x.mp4"
    a.write_bytes(b"old")
    with pytest.raises(FileExistsError, match="x.npz: already exists"):
        with atomic_paths([a, b]): pass
    with pytest.raises(RuntimeError):
        with atomic_paths([a, b], overwrite=True) as t:
            t[a].write_bytes(b"new"); raise RuntimeError("encoder failed")
    assert a.read_bytes() == b"old" and not b.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["x.npz"]
    with atomic_paths([a, b], overwrite=True) as t:
        for p in t.values(): p.write_bytes(b"new")
    assert a.read_bytes() == b.read_bytes() == b"new"
    assert oct(a.stat().st_mode & 0o777) != oct(0o600)          # normal permissions, not mkstemp's private ones


@pytest.mark.parametrize("value", [float("nan"), float("inf"), -float("inf"), 1e400, "3", None, True])
def test_check_number_refuses(value):
    with pytest.raises(ValueError, match="--guidance must be"):
        check_number("--guidance", value, 0, 50)


@pytest.mark.parametrize("dtype", [np.float16, np.float32, np.float64, np.int32])
def test_as_float_tensor_dtypes(dtype):
    t, was_np = as_float_tensor(np.ones((3, 24, 3), dtype), "joints", (..., 24, 3))
    assert was_np and t.dtype.is_floating_point and float(t.sum()) == 3 * 24 * 3
