"""Who may talk to the daemon: ZeroMQ CURVE beyond loopback, ipc sockets by group.

- A socket bound beyond loopback (``tcp://0.0.0.0:5559``, an interface, a LAN address)
  speaks CURVE (``[security] curve_secret``): traffic encrypted, and a client must know
  the daemon's public key; with ``curve_clients`` (a directory of client public keys) only
  those clients get in (ZAP, ``zmq.auth``). The control socket beyond loopback requires
  ``curve_clients``: it takes marks and new surveys. Loopback and ipc endpoints stay
  plain, for the local tools. ``insecure = true`` serves the network without CURVE.
- An ipc socket is made mode 0660, group ``ipc_group`` (or the daemon's): only that group
  reads the stream or sends requests through it.

Keys are ZeroMQ certificates as ``zmq.auth`` reads them (``NAME.key`` public, 0644;
``NAME.key_secret`` with both keys, 0600), made by ``insd keys``; keys in messages and
options are Z85 text (40 characters).
"""

from __future__ import annotations

import datetime
import grp
import ipaddress
import os
from pathlib import Path

import zmq

LOOPBACK_NAMES = ("localhost", "ip6-localhost")
_BANNER = "#   ****  Generated on {} by insd keys  ****\n#   ZeroMQ CURVE {} Certificate\n{}\n"


class KeyFileError(ValueError):
    """A key file that cannot be used (named, with why)."""


def is_local(endpoint: str) -> bool:
    """True for ipc and inproc endpoints and tcp on a loopback address (127.0.0.0/8,
    ::1, localhost); everything else (0.0.0.0, *, an interface, any other transport)
    reaches beyond this machine."""
    if endpoint.startswith(("ipc://", "inproc://")):
        return True
    if not endpoint.startswith("tcp://"):
        return False
    host = endpoint[6:].rsplit(":", 1)[0].split(";")[-1].strip("[]")
    if host in LOOPBACK_NAMES:
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def write_keypair(directory: str | Path, name: str, force: bool = False) -> tuple[Path, Path, str]:
    """A new CURVE keypair as ``directory/name.key`` (public, 0644) and
    ``directory/name.key_secret`` (both keys, created 0600: never readable by others, not
    even for a moment); refuses to replace existing files unless ``force``. Returns the
    two paths and the public key (Z85)."""
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    public, secret = zmq.curve_keypair()
    pub_path, sec_path = d / f"{name}.key", d / f"{name}.key_secret"
    now = datetime.datetime.now().isoformat(timespec="seconds")
    pub_text = (
        _BANNER.format(now, "Public", "#   Give it to whoever must know the key.")
        + f'\nmetadata\ncurve\n    public-key = "{public.decode()}"\n'
    )
    sec_text = (
        _BANNER.format(now, "**Secret**", "#   Keep it: readable by its owner only.")
        + f'\nmetadata\ncurve\n    public-key = "{public.decode()}"\n'
        f'    secret-key = "{secret.decode()}"\n'
    )
    flags = os.O_WRONLY | os.O_CREAT | (os.O_TRUNC if force else os.O_EXCL)
    for path, text, mode in ((sec_path, sec_text, 0o600), (pub_path, pub_text, 0o644)):
        fd = os.open(path, flags, mode)
        try:
            os.fchmod(fd, mode)  # an existing file replaced with --force keeps no old mode
            os.write(fd, text.encode())
        finally:
            os.close(fd)
    return pub_path, sec_path, public.decode()


def _read_keys(path: str | Path) -> tuple[bytes, bytes | None]:
    import zmq.auth
    from zmq.utils import z85

    p = Path(path)
    if not p.exists():
        raise KeyFileError(f"{p}: file not found")
    try:
        public, secret = zmq.auth.load_certificate(p)
    except OSError as e:
        raise KeyFileError(f"{p}: {e.strerror or e}") from None
    except ValueError:
        raise KeyFileError(f"{p}: no public key in it (not a ZeroMQ certificate)") from None
    for key in (public, secret):
        try:
            ok = key is None or len(z85.decode(key)) == 32
        except (ValueError, KeyError, UnicodeDecodeError):
            ok = False
        if not ok:
            raise KeyFileError(f"{p}: a key in it is not 40 characters of Z85")
    return public, secret


def load_public(path: str | Path) -> bytes:
    """The public key (Z85) of a certificate file (``.key`` or ``.key_secret``)."""
    return _read_keys(path)[0]


def load_keypair(path: str | Path, private: bool = True) -> tuple[bytes, bytes]:
    """(public, secret) of a ``.key_secret`` file; with ``private`` it must be readable
    by its owner only (mode 0600 or 0400)."""
    public, secret = _read_keys(path)
    if not secret or len(secret) != 40:
        raise KeyFileError(f"{path}: no secret key in it (the .key_secret file, from insd keys)")
    mode = os.stat(path).st_mode & 0o777
    if private and mode & 0o077:
        raise KeyFileError(f"{path}: mode {mode:04o}, readable by others: chmod 600 {path}")
    return public, secret


def client_keys(directory: str | Path) -> list[bytes]:
    """The public keys of ``directory/*.key`` (at least one)."""
    d = Path(directory)
    if not d.is_dir():
        raise KeyFileError(f"{d}: not a directory (of client public keys, *.key)")
    keys = [load_public(p) for p in sorted(d.glob("*.key"))]
    if not keys:
        raise KeyFileError(f"{d}: no client public key (*.key) in it")
    return keys


def serve_curve(sock: zmq.Socket, keypair: tuple[bytes, bytes]) -> None:
    """Make ``sock`` a CURVE server with the daemon's keypair (before it binds)."""
    sock.curve_publickey, sock.curve_secretkey = keypair
    sock.curve_server = True


def connect_curve(
    sock: zmq.Socket, server_key: bytes | str, keypair: tuple[bytes, bytes] | None = None
) -> None:
    """Make ``sock`` a CURVE client of the server whose public key is ``server_key``
    (Z85), as ``keypair`` (public, secret; None: a new one, for servers that let any
    client in). Before it connects."""
    sock.curve_serverkey = server_key.encode() if isinstance(server_key, str) else server_key
    public, secret = keypair or zmq.curve_keypair()
    sock.curve_publickey = public.encode() if isinstance(public, str) else public
    sock.curve_secretkey = secret.encode() if isinstance(secret, str) else secret


def start_authenticator(ctx: zmq.Context, clients: str | Path):
    """Let in only the CURVE clients whose public keys are in ``clients`` (``*.key``), on
    every socket of ``ctx``; returns the authenticator (``.stop()`` it at the end)."""
    from zmq.auth.thread import ThreadAuthenticator

    auth = ThreadAuthenticator(ctx)
    auth.start()
    auth.configure_curve(domain="*", location=str(clients))
    return auth


def group_id(name: str | None) -> int | None:
    """The gid of group ``name`` (None: None); KeyFileError if there is no such group."""
    if name is None:
        return None
    try:
        return grp.getgrnam(name).gr_gid
    except KeyError:
        raise KeyFileError(f"no group {name!r} on this machine") from None


def restrict_ipc(endpoint: str, gid: int | None = None) -> Path | None:
    """Make an ipc endpoint's socket file mode 0660 and, with ``gid``, that group's (right
    after its bind). Returns the path (None for other transports)."""
    if not endpoint.startswith("ipc://"):
        return None
    path = Path(endpoint[6:])
    if gid is not None:
        os.chown(path, -1, gid)
    os.chmod(path, 0o660)
    return path
