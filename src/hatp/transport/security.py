"""A bus closed to strangers: Zenoh authentication (user/password, TLS certificates or both) and
access control per key.

User/password: every computer of a cell gets the same dictionary file, one ``user:password`` per
line, with one user per role (:data:`ROLES`). TLS: a folder with the cell's CA certificate
(``ca.pem``) and, per role, a certificate signed by it whose common name is the role
(``<role>.pem``, ``<role>.key``); every link is then TLS with certificates checked both ways.
A node logs in as its role; a peer that brings no credentials, or wrong ones (a password not in
the dictionary, a certificate of another CA), is refused before it can say anything. Each node
then accepts a message kind on a key only from the roles that own it (:func:`owners`): only the
cell node puts execution results, only the central node puts execution requests and queries the
planner, only the recogniser puts gestures, a heartbeat only from the node it names. Loopback
needs none of this; a node that listens on another address refuses to start without it
(:func:`check_listen`).
"""

from __future__ import annotations

import ipaddress
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hatp.errors import Issue, ModelError
from hatp.transport.keys import CellKeys, check_chunk

ROLES = ("central", "cell", "planner", "recogniser", "pose", "operator")
"""The users of a cell's dictionary: one per node role (``cell`` is the sim-cell node, by its
heartbeat name) and ``operator`` for scripts that send commands."""


@dataclass(frozen=True)
class Credentials:
    """How a node logs in to the others, and whom it lets in.

    Attributes:
        user: This node's user (its role).
        password: Its password.
        dictionary: The dictionary file (every user and password of the cell).
        users: The users in the dictionary.
    """

    user: str
    password: str
    dictionary: Path
    users: frozenset[str]


@dataclass(frozen=True)
class TlsFiles:
    """A node's TLS material (PEM files).

    Attributes:
        ca: The cell's CA certificate: peers must present a certificate it signed.
        certificate: This node's certificate (common name: its role).
        key: Its private key.
    """

    ca: Path
    certificate: Path
    key: Path

    def to_zenoh(self) -> dict[str, Any]:
        """Zenoh's ``transport/link/tls`` section: mutual TLS, both ways."""
        cert, key = str(self.certificate), str(self.key)
        return {
            "root_ca_certificate": str(self.ca),
            "listen_certificate": cert,
            "listen_private_key": key,
            "connect_certificate": cert,
            "connect_private_key": key,
            "enable_mtls": True,
        }


def load_tls(folder: Path, user: str) -> TlsFiles:
    """The TLS files of ``user`` in ``folder``: ``ca.pem``, ``<user>.pem``, ``<user>.key``.

    Raises:
        ModelError: one of them is missing (named).
    """
    files = TlsFiles(folder / "ca.pem", folder / f"{user}.pem", folder / f"{user}.key")
    for path in (files.ca, files.certificate, files.key):
        if not path.is_file():
            raise ModelError(Issue("no such file", file=path, field="--tls-dir"))
    return TlsFiles(files.ca.resolve(), files.certificate.resolve(), files.key.resolve())


def tls_endpoint(endpoint: str) -> str:
    """``endpoint`` over TLS (``tcp/h:p`` -> ``tls/h:p``): with certificates, every link is TLS."""
    scheme, sep, address = endpoint.partition("/")
    return f"tls/{address}" if sep and scheme == "tcp" else endpoint


def load_credentials(path: Path, user: str) -> Credentials:
    """The credentials of ``user`` from the dictionary file ``path``.

    Raises:
        ModelError: the file cannot be read, a line is not ``user:password`` (naming the
            line), or ``user`` has no password in it.
    """
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ModelError(Issue(f"cannot read: {exc}", file=path, field="--auth-file")) from None
    passwords: dict[str, str] = {}
    for number, line in enumerate(text.splitlines(), start=1):
        name, sep, password = line.partition(":")
        try:
            check_chunk(name)
        except ValueError:
            name = ""
        if not sep or not name or not password or name in passwords:
            raise ModelError(
                Issue(
                    "expected user:password (a user once, letters, digits, _ . -)",
                    file=path,
                    line=number,
                    field="--auth-file",
                )
            )
        passwords[name] = password
    if user not in passwords:
        raise ModelError(Issue(f"no password for user {user!r}", file=path, field="--auth-file"))
    return Credentials(user, passwords[user], path.resolve(), frozenset(passwords))


def owners(keys: CellKeys) -> dict[tuple[str, str], frozenset[str]]:
    """(Zenoh message kind, key expression) -> the roles that may send it; every other user's
    are refused."""
    central = frozenset({"central"})
    out = {
        ("put", keys.command): frozenset({"central", "operator"}),
        ("put", keys.gesture): frozenset({"recogniser"}),
        ("put", keys.skeleton()): frozenset({"pose"}),
        ("put", keys.exec_result): frozenset({"cell"}),
        ("query", keys.planner): central,
        ("reply", keys.planner): frozenset({"planner"}),
    }
    for key in (keys.plan, keys.dispatch, keys.status, keys.world, keys.event):
        out[("put", key)] = central
    for key in (keys.exec_request, keys.exec_control):
        out[("put", key)] = central
    for role in ROLES:
        out[("put", keys.heartbeat(role))] = frozenset({role})
    return out


def access_control(
    keys: CellKeys, users: frozenset[str], *, passwords: bool = True, certificates: bool = False
) -> dict[str, Any]:
    """Zenoh's ``access_control`` section: incoming messages of an owned kind and key are denied
    from every user that does not own them; the rest is allowed (only authenticated peers get
    this far).

    Args:
        keys: The cell's keys.
        users: Every user that can log in (the dictionary's; with certificates only, the roles).
        passwords: Peers are known by their user name (user/password authentication).
        certificates: Peers are known by their certificate's common name (TLS); with both, a
            peer is a user when both name it.
    """
    rules: list[dict[str, Any]] = []
    policies: list[dict[str, Any]] = []
    for (kind, key), allowed in sorted(owners(keys).items()):
        others = sorted(users - allowed)
        if not others:
            continue
        rule = f"{kind} {key}"
        rules.append(
            {
                "id": rule,
                "permission": "deny",
                "flows": ["ingress"],
                "messages": [kind],
                "key_exprs": [key],
            }
        )
        policies.append({"rules": [rule], "subjects": [f"user {u}" for u in others]})
    return {
        "enabled": True,
        "default_permission": "allow",
        "rules": rules,
        "subjects": [
            {
                "id": f"user {u}",
                **({"usernames": [u]} if passwords else {}),
                **({"cert_common_names": [u]} if certificates else {}),
            }
            for u in sorted(users)
        ],
        "policies": policies,
    }


def is_loopback(endpoint: str) -> bool:
    """Whether a Zenoh endpoint (``tcp/127.0.0.1:7447``, ``tcp/[::1]:0``, ``tcp/localhost:1``)
    is on this computer only."""
    _, _, address = endpoint.partition("/")
    host = address.rsplit(":", 1)[0].split("#", 1)[0].strip("[]")
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def check_listen(
    listen: tuple[str, ...], credentials: Credentials | None, tls: TlsFiles | None = None
) -> None:
    """Refuse to listen beyond loopback without authentication (user/password, or TLS
    certificates on a ``tls/`` endpoint).

    Raises:
        ModelError: an endpoint that is not on loopback, and no authentication on it.
    """
    for endpoint in listen:
        authenticated = credentials is not None or (tls is not None and endpoint.startswith("tls/"))
        if not authenticated and not is_loopback(endpoint):
            raise ModelError(
                Issue(
                    f"{endpoint} is reachable from other computers: give --auth-file FILE "
                    "(user:password lines, one user per role) or --tls-dir DIR to listen there",
                    field="--listen",
                )
            )
