"""Live streaming to browsers: message schema (``messages``); the websocket
server is a thin shell around it (docs/websocket-protocol.md)."""

from gateway.stream.messages import (
    MAX_CLIENT_MESSAGE_BYTES,
    SAMPLE_CHANNELS,
    SCHEMA_VERSION,
    ClientMessage,
    ProtocolError,
    ServerMessage,
    encode_message,
    encode_samples,
    parse_client_message,
    parse_server_message,
)

__all__ = [
    "MAX_CLIENT_MESSAGE_BYTES",
    "SAMPLE_CHANNELS",
    "SCHEMA_VERSION",
    "ClientMessage",
    "ProtocolError",
    "ServerMessage",
    "encode_message",
    "encode_samples",
    "parse_client_message",
    "parse_server_message",
]
