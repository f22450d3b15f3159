"""Dask schedulers for sweeps: addresses checked, schedulers probed before connecting.

A ``distributed.Client`` pointed at something that is not a Dask scheduler (a web
server, say) waits forever; :func:`dask_client` first checks the address's form
(:func:`scheduler_address`) and that what answers there greets like a Dask scheduler
(:func:`probe_scheduler`, with a timeout), and refuses with one line otherwise.
"""

from __future__ import annotations

import socket

from reatool.errors import InputError

__all__ = ["SCHEDULER_TIMEOUT", "scheduler_address", "probe_scheduler", "dask_client",
           "close_client"]


SCHEDULER_TIMEOUT = 10.0
"""Seconds to wait for a Dask scheduler to connect and greet."""


def scheduler_address(text: str) -> tuple[str, str, int]:
    """``(scheme, host, port)`` of a scheduler address ``[scheme://]host:port``.

    Parameters
    ----------
    text : str
        The address (``tcp://127.0.0.1:8786``; without a scheme, ``tcp``).

    Returns
    -------
    (str, str, int)
        Scheme, host (an IPv6 literal without its brackets) and port.

    Raises
    ------
    InputError
        Not of that form (keyed ``--scheduler``).
    """
    example = "give scheme://host:port, e.g. tcp://127.0.0.1:8786"
    raw = str(text).strip()
    scheme, sep, rest = raw.partition("://")
    if not sep:
        scheme, rest = "tcp", raw
    if not scheme.isidentifier():
        raise InputError(f"{text!r} is not a scheduler address; {example}", key="--scheduler")
    host, colon, port = rest.rpartition(":")
    if host.startswith("[") and host.endswith("]"):
        host = host[1:-1]  # an IPv6 literal
    if not colon or not host or any(c.isspace() for c in host) or "/" in host:
        reason = "has no port" if not colon and rest and " " not in rest else "is not a " \
            "scheduler address"
        raise InputError(f"{text!r} {reason}; {example}", key="--scheduler")
    if not port.isdigit() or not 0 < int(port) < 65536:
        raise InputError(f"{text!r}: the port must be a number from 1 to 65535; {example}",
                         key="--scheduler")
    return scheme, host, int(port)


def probe_scheduler(host: str, port: int, timeout: float) -> str | None:
    """None if the server at host:port sends a Dask handshake; else what went wrong.

    A Dask server writes its handshake as soon as a connection is accepted: a message
    whose first 8 bytes are its length (little-endian).  A web server writes nothing
    until it gets a request.

    Parameters
    ----------
    host : str
        Host name or address.
    port : int
        TCP port.
    timeout : float
        Seconds to wait for the connection and for the handshake's first 8 bytes.

    Returns
    -------
    str or None
        The reason, one clause, for a message.
    """
    head, connected = b"", False
    try:
        with socket.create_connection((host, port), timeout=timeout) as sock:
            connected = True
            sock.settimeout(timeout)
            while len(head) < 8:
                chunk = sock.recv(8 - len(head))
                if not chunk:
                    break
                head += chunk
    except TimeoutError:
        if not connected:
            return f"no answer within {timeout:g} s"
    except OSError as exc:
        return exc.strerror or str(exc)
    if not head:
        return (f"something answers there but sent no Dask handshake within {timeout:g} s "
                "(is it a Dask scheduler?)")
    if len(head) < 8:
        return "something answers there but not as a Dask scheduler"
    n = int.from_bytes(head, "little")
    if not 8 <= n < 2 ** 24:
        return "something answers there but not as a Dask scheduler"
    return None


def dask_client(scheduler, timeout: float | None = None):
    """``(client, owned)``: the given client, or a new one connected to an address.

    Parameters
    ----------
    scheduler : str or distributed.Client
        A scheduler address (:func:`scheduler_address`) or a connected client.
    timeout : float, optional
        Seconds to wait for the scheduler (default :data:`SCHEDULER_TIMEOUT`).

    Returns
    -------
    (distributed.Client, bool)
        The client, and whether it was made here (the caller closes it:
        :func:`close_client`).

    Raises
    ------
    InputError
        No ``distributed``; a malformed address; nothing reachable there, or something
        that is not a Dask scheduler (probed with a timeout before connecting: a web
        server would keep the client waiting forever).
    """
    try:
        from distributed import Client
    except ImportError:
        raise InputError("--scheduler needs the optional extra: pip install "
                         "'reatool[dask]'", key="--scheduler") from None
    if isinstance(scheduler, Client):
        return scheduler, False
    timeout = SCHEDULER_TIMEOUT if timeout is None else timeout
    scheme, host, port = scheduler_address(scheduler)
    if scheme == "tcp":
        why = probe_scheduler(host, port, timeout)
        if why is not None:
            raise InputError(f"cannot use the Dask scheduler at {scheduler}: {why}",
                             key="--scheduler")
    try:
        return Client(f"{scheme}://{host}:{port}" if "://" not in str(scheduler)
                      else str(scheduler), timeout=f"{timeout:g}s"), True
    except (OSError, ValueError, TypeError) as exc:
        raise InputError(f"cannot reach the Dask scheduler ({exc})", key="--scheduler") from None


def close_client(client) -> None:
    """Close a client :func:`dask_client` connected (not one it was given).

    Parameters
    ----------
    client : (Client, bool) or None
        :func:`dask_client`'s ``(client, owned)``; None: nothing to close.
    """
    if client is not None and client[1]:
        client[0].close()
