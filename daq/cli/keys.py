"""``insd keys [NAME]``: a CURVE keypair for the daemon or a client (daq.security); and the
``--server-key`` / ``--key`` options of the commands that connect to the daemon."""

from __future__ import annotations

import sys
from pathlib import Path


def register(sub) -> None:
    p = sub.add_parser(
        "keys",
        help="make a CURVE keypair (the daemon's, or a client's with --client)",
        description="Write NAME.key (the public key, to hand out) and NAME.key_secret (both "
        "keys, mode 0600: keep it) in --dir, and print the public key. The daemon's goes "
        "to [security] curve_secret; a client's public key goes into the daemon's "
        "curve_clients directory, its .key_secret to the client's --key.",
    )
    p.add_argument("name", nargs="?", default="server", help="file name (default: server)")
    p.add_argument("--dir", "-d", default=".", help="where to write them (default: here)")
    p.add_argument("--client", action="store_true", help="a client's keypair (the hints)")
    p.add_argument("--force", action="store_true", help="replace existing files")
    p.set_defaults(func=run)


def run(args) -> int:
    from daq.security import write_keypair

    try:
        pub, sec, key = write_keypair(args.dir, args.name, force=args.force)
    except FileExistsError as e:
        print(f"insd keys: {e.filename} exists (--force replaces it)", file=sys.stderr)
        return 2
    except OSError as e:
        print(f"insd keys: {args.dir}: {e.strerror or e}", file=sys.stderr)
        return 2
    print(key)
    if args.client:
        print(
            f"{pub}: the client's public key: copy it into the daemon's "
            "[security] curve_clients directory",
            file=sys.stderr,
        )
        print(f"{sec}: the client's keypair (mode 0600): its --key", file=sys.stderr)
    else:
        print(
            f"{pub}: the daemon's public key: give it to the clients (--server-key)",
            file=sys.stderr,
        )
        print(
            f"{sec}: the daemon's keypair (mode 0600): [security] curve_secret, readable "
            "by the daemon's user only (systemd: LoadCredential=, docs/daemon.md)",
            file=sys.stderr,
        )
    return 0


def add_curve_arguments(p) -> None:
    """``--server-key`` and ``--key`` for a command that connects to the daemon."""
    p.add_argument(
        "--server-key",
        metavar="FILE|KEY",
        help="the daemon's public key (its .key file, or the 40 characters) for an "
        "endpoint beyond loopback (CURVE)",
    )
    p.add_argument(
        "--key",
        metavar="FILE.key_secret",
        help="this client's keypair, when the daemon lists its clients",
    )


def curve_kwargs(args) -> dict:
    """``server_key`` and ``keypair`` for daq.client from the options ({} without);
    SystemExit(2) naming the option when a key cannot be read."""
    from daq.security import KeyFileError, load_keypair, load_public

    out: dict = {}
    try:
        if getattr(args, "server_key", None):
            v = args.server_key
            out["server_key"] = (
                v.encode() if len(v) == 40 and not Path(v).exists() else (load_public(v))
            )
        if getattr(args, "key", None):
            if "server_key" not in out:
                raise KeyFileError("--key needs --server-key (the daemon's public key)")
            out["keypair"] = load_keypair(args.key)
    except KeyFileError as e:
        print(f"insd: {e}", file=sys.stderr)
        raise SystemExit(2) from None
    return out
