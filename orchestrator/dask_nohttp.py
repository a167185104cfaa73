"""Dask preload: the worker process starts no HTTP server (see :mod:`orchestrator.dask_cluster`).

Imported by a worker (``preload``) before it starts; replaces ``ServerNode.start_http_server``
in that process by :func:`no_http_server`, which opens nothing.
"""

from __future__ import annotations

import distributed.node as _node


def no_http_server(self, routes, dashboard_address, default_port=0, ssl_options=None) -> None:
    """Start no HTTP server: no dashboard, /health or /metrics port (services lack "dashboard")."""


_node.ServerNode.start_http_server = no_http_server
