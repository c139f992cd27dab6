"""What crosses a process boundary, defined once (docs/architecture.md, "Contracts").

The gateway, the backend and (through generated TypeScript) the front end import
these definitions instead of keeping copies: websocket messages (``ws``), task
recordings and their metadata (``recording``), websocket tickets and roles
(``tickets``), protocol template names (``protocols``) and shared defaults
(``defaults``). Standard library and pydantic only, plus training's schemas
(protocol and task parameters); never the gateway or the backend.

``python -m contracts`` writes the JSON Schemas the front end's types are
generated from, and the example messages its tests are built from.
"""
