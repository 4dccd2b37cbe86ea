"The benchmarks' shared description of the machine (benchmarks/bench_common.py)."
from script_module import load_script

bc = load_script("benchmarks/bench_common.py")

CPUINFO = """processor\t: 0
vendor_id\t: GenuineIntel
model name\t: Intel(R) Xeon(R) Platinum 8481C CPU @ 2.70GHz
flags\t\t: fpu sse2 avx2 avx512f avx512_bf16 amx_tile amx_bf16

processor\t: 1
model name\t: another name that must not win
flags\t\t: fpu
"""


def test_cpu_info_reads_the_first_processor(tmp_path):
    (tmp_path / "cpuinfo").write_text(CPUINFO)
    name, bf16 = bc.cpu_info(tmp_path / "cpuinfo")
    assert name == "Intel(R) Xeon(R) Platinum 8481C CPU @ 2.70GHz"
    assert bf16 == ["amx_bf16", "avx512_bf16"]


def test_cpu_info_without_bf16_units_or_without_a_file(tmp_path):
    (tmp_path / "cpuinfo").write_text("model name\t: AMD EPYC 7B13\nflags\t\t: fpu avx2 amx_tile\n")
    assert bc.cpu_info(tmp_path / "cpuinfo") == ("AMD EPYC 7B13", [])
    name, bf16 = bc.cpu_info(tmp_path / "missing")           # no /proc: what platform knows, and no claim of bf16
    assert name and bf16 == []


def test_machine_names_the_versions_and_threads():
    import numpy as np, torch
    line = bc.machine(np)
    assert f"torch {torch.__version__}" in line and f"numpy {np.__version__}" in line
    assert f"{torch.get_num_threads()} torch thread(s)" in line and "bf16 units:" in line
    assert bc.DEMO_FULL.is_file() and bc.DEMO_FULL.as_posix().endswith(bc.DEMO_FULL_NAME)
