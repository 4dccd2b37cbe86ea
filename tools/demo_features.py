"""Store the music features of the bundled demo track in the package, so that the first `longdancediff dance` after
installing computes none.

They are written as entries of the feature cache (`music_features(cache_dir=...)`), keyed like any other: by the
track's bytes, the feature set of the bundled model, the span a dance reads, `FEATURE_VERSION` and librosa's version.
Two entries: the whole track (`dance` without `--seconds`) and the span that `dance --seconds S` reads, for each S
given. With another librosa, or after a change of the features, the keys no longer match and the features are
computed as usual: rerun this script then (tests/test_cli.py checks that the stored entries are current).

    python tools/demo_features.py [--seconds 20]
"""
import argparse

from longdancediff.cli import DEMO_FEATURES, _asset, bundled_checkpoint, bundled_music
from longdancediff.sampling import _load_music, load_dance_model


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, nargs="*", default=[20.0], help="dance lengths whose span to store")
    args = ap.parse_args()
    config = load_dance_model(bundled_checkpoint()).config
    out = _asset(DEMO_FEATURES)
    old = set(out.glob(f"{config.feature_set}-*.npy"))
    for seconds in [None] + args.seconds:
        _load_music(bundled_music(), config, cache_dir=[out], seconds=seconds)   # the path `generate` takes
    new = set(out.glob(f"{config.feature_set}-*.npy"))
    for p in sorted(new): print(f"{p} ({p.stat().st_size} bytes){'' if p in old else ' new'}")


if __name__ == "__main__":
    main()
