"""`pwoc3d weights`: list the authors' published weights, download and convert them."""

import argparse

from pwoc3d_keras.cli import EXIT_OK

_EPILOG = """\
The published weights are the authors' zips of TensorFlow 2 checkpoints. A name
(kitti, ft3d, ...) is downloaded once, checked (zip CRC, every checkpoint key of
the network with its shape) and converted to Keras weights in the cache folder,
<KERAS_HOME or ~/.keras>/models/pwoc3d/; later uses read that file offline.
Every command that takes WEIGHTS takes these names too, e.g.

  pwoc3d predict kitti l0.png r0.png l1.png r1.png -o results
  pwoc3d convert kitti -o pwoc3d-kitti.keras

Without network access, download the zip by hand and put it in the cache folder
(as the zip name `pwoc3d weights list` shows), or unzip it and run
`pwoc3d convert UNZIPPED/.../pwoc3d-kitti -o <cache folder>/pwoc3d-kitti.weights.h5`.
"""


def add_parser(subparsers):
    parser = subparsers.add_parser(
        "weights",
        help="list, download and convert the authors' published weights",
        description="The authors' published PWOC-3D weights, by name.",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    actions = parser.add_subparsers(dest="action", metavar="ACTION", required=True)
    listing = actions.add_parser(
        "list", help="name, description, URL, and whether and where each is cached",
        description="Show every published name with its description, the URL of its zip, "
                    "and whether its converted weights are cached (and where).",
    )
    listing.set_defaults(run=run)
    download = actions.add_parser(
        "download", help="fetch and convert weights into the cache",
        description="Download each named zip (unless cached), check it and convert the named "
                    "checkpoint to Keras weights in the cache folder. Exit status 1 if a "
                    "download fails (no network, an interrupted or corrupt download).",
    )
    download.add_argument("names", nargs="+", metavar="NAME", help="published weights, e.g. kitti ft3d")
    download.set_defaults(run=run)


def run(args):
    from pwoc3d_keras.models import pretrained

    if args.action == "list":
        print(f"cache folder: {pretrained.cache_folder()}")
        for name, entry in pretrained.PRETRAINED.items():
            path = pretrained.cached_weights_path(name)
            print(f"\n{name}: {entry.description}\n"
                  f"  url:    {pretrained.download_url(entry)} (zip {entry.archive}, "
                  f"checkpoint {entry.stem})\n"
                  f"  cached: {f'yes, {path}' if path.is_file() else 'no'}")
        return EXIT_OK
    entries = [pretrained.weights_entry(name) for name in args.names]
    for entry in entries:
        path = pretrained.cached_weights_path(entry.name)
        if path.is_file():
            print(f"{entry.name}: cached at {path}")
            continue
        print(f"{entry.name}: not cached; fetching and converting checkpoint {entry.stem} of "
              f"{pretrained.download_url(entry)}")
        print(f"{entry.name}: converted to {pretrained.pretrained_weights(entry.name)}")
    return EXIT_OK
