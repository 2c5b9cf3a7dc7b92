"""Chunks of a sweep on a Dask distributed cluster: `local` starts a LocalCluster on this
machine (one single-threaded worker process per core), anything else is a scheduler
address. Workers run sweep.chunk.run_chunk, which is pure, so results do not depend
on where a chunk ran; the caller stores them as they arrive."""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from typing import Any


def run_chunks(run_chunk: Callable[..., list[dict]], address: str, base: dict[str, Any], varies: list, chunks: list,
               histories: bool = False) -> Iterator[list[dict]]:
    """Yield each chunk's rows as it completes."""
    from distributed import Client, LocalCluster, as_completed

    cluster = None
    if address == "local":
        cluster = LocalCluster(n_workers=os.cpu_count() or 1, threads_per_worker=1, processes=True,
                               dashboard_address=None)
        client = Client(cluster)
    else:
        client = Client(address)
    try:
        futures = [client.submit(run_chunk, base, varies, chunk, histories, pure=False) for chunk in chunks]
        for future in as_completed(futures):
            yield future.result()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def reachable(address: str, timeout: float = 10.0) -> str | None:
    """None if a Dask scheduler answers at `address` within `timeout` s, else why not. A
    TCP address is tried with a plain socket first: a port nobody listens on is refused at
    once, where Dask's client retries until its timeout."""
    import socket
    from urllib.parse import urlsplit

    from distributed import Client

    try:
        parts = urlsplit(address)
        parts.port  # noqa: B018 - a port that is no number raises here
    except ValueError as exc:  # tcp://[::1 (an unclosed bracket), a port past 65535
        return f"not an address ({exc})"
    if parts.scheme == "tcp" and parts.hostname:
        try:
            socket.create_connection((parts.hostname, parts.port or 8786), timeout=timeout).close()
        except (OSError, ValueError) as exc:
            return f"{type(exc).__name__}: {exc}".splitlines()[0]
    try:
        Client(address, timeout=timeout).close()
    except (OSError, TimeoutError, ValueError) as exc:
        return f"{type(exc).__name__}: {exc}".splitlines()[0]
    return None
