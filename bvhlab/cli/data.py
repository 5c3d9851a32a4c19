"""``bvhlab data list | fetch NAME... | path NAME | verify [DIR]``: the registry of real files."""

from __future__ import annotations

from bvhlab import data


def register(sub) -> None:
    p = sub.add_parser("data", help="list, fetch, locate and verify the registered meshes")
    actions = p.add_subparsers(dest="action", required=True)
    actions.add_parser("list", help="every registered file, its size, triangles, licence, source")
    f = actions.add_parser("fetch", help="download files into the per-user cache (checked)")
    f.add_argument("names", nargs="+", metavar="NAME", help="registered names, or 'all'")
    w = actions.add_parser("path", help="print the local path of a file (never downloads)")
    w.add_argument("name", metavar="NAME")
    v = actions.add_parser("verify", help="check the files of a folder against the registry")
    v.add_argument(
        "folder",
        nargs="?",
        default=None,
        metavar="DIR",
        help="default: $BVHLAB_DATA, else the cache",
    )
    v.add_argument("--all", action="store_true", help="a missing file is a failure too")
    p.set_defaults(func=run)


def _entry(name: str) -> data.DataFile:
    try:
        return data.entry(name)
    except KeyError as err:
        raise ValueError(err.args[0]) from None


def run(args) -> int:
    if args.action == "list":
        print(f"{'name':20s} {'file':16s} {'bytes':>10s} {'triangles':>10s}  licence / source")
        for item in data.FILES:
            tris = f"{item.triangles:,}" if item.triangles is not None else "-"
            print(f"{item.name:20s} {item.file:16s} {item.size:>10,} {tris:>10s}  {item.licence}")
            parts = ", ".join(map(str, item.articles)) or "none"
            print(f"{'':60s}series parts: {parts}; {item.url}")
        print(f"mirror (BVHLAB_DATA): {data.mirror_dir() or 'unset'}; cache: {data.cache_dir()}")
        return 0
    if args.action == "fetch":
        names = [f.name for f in data.FILES] if args.names == ["all"] else args.names
        for item in [_entry(n) for n in names]:  # every name checked before any download
            print(data.fetch(item.name, progress=True))
        return 0
    if args.action == "path":
        item = _entry(args.name)
        path = data.locate(item.name)
        if path is None:
            raise ValueError(data.missing_message(item.name))
        print(path)
        return 0
    folder = args.folder or data.mirror_dir() or data.cache_dir()
    report = data.verify(folder)
    for file, state in report.items():
        print(f"{state:8s} {file}" if state in ("ok", "missing") else f"BAD      {file}: {state}")
    bad = [f for f, s in report.items() if s not in ("ok", "missing")]
    missing = [f for f, s in report.items() if s == "missing"]
    ok = len(report) - len(bad) - len(missing)
    print(f"{folder}: {ok} ok, {len(missing)} missing, {len(bad)} bad")
    if bad:
        raise ValueError(
            f"{len(bad)} file(s) in {folder} do not match the registry: {', '.join(bad)}"
        )
    if missing and args.all:
        raise ValueError(
            f"{len(missing)} registered file(s) missing in {folder}: {', '.join(missing)}"
        )
    return 0
