"""Run one library function on crafted files in a fresh process, measuring each call's time and peak memory growth."""
import json, os, subprocess, sys

_SCRIPT = r"""
import importlib, json, resource, sys, time, warnings
warnings.simplefilter("ignore")
module, name = sys.argv[1].rsplit(".", 1)
fn = getattr(importlib.import_module(module), name)
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
out = {}
for path in sys.argv[2:]:
    t = time.time()
    try: fn(path); err = None
    except Exception as e: err = [type(e).__name__, str(e)]
    out[path] = [time.time() - t, (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - base) / 1024, err]
print(json.dumps(out))
"""

def probe(function: str, paths) -> dict:
    "`function` ('module.name') on each path in one fresh process: {path: [seconds, peak RSS growth in MB, [type, message] or None]}."
    r = subprocess.run([sys.executable, "-c", _SCRIPT, function, *map(str, paths)], capture_output=True, text=True,
                       timeout=300, env={**os.environ, "OMP_NUM_THREADS": "1"})
    assert r.returncode == 0, r.stderr[-2000:]
    return json.loads(r.stdout.strip().splitlines()[-1])
