"""Live streaming to browsers: the websocket server and its worker process, a thin
shell around the message schema in :mod:`contracts.ws` (docs/websocket-protocol.md);
``messages`` writes the hot-path ``samples`` batches."""
