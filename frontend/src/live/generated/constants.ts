// Generated from frontend/ws-schema.json (contracts/ws.py) by scripts/generate-ws.mjs.
// Do not edit: change the pydantic models and run `make openapi`.

export const SCHEMA_VERSION = 1 as const;
export const MAX_CLIENT_MESSAGE_BYTES = 65536 as const;
export const SAMPLE_CHANNELS = ["t","theta_1","theta_2","theta_ref","theta_upper","theta_lower","omega_1","omega_2","duty"] as const;
export const NULLABLE_CHANNELS = ["theta_ref","theta_upper","theta_lower"] as const;
export const LIMB_POSITION_MAX_DEG = 360 as const;
export const LIMB_VELOCITY_MAX_DPS = 1000 as const;
export const PROTOCOL_TEMPLATES = ["adaptive-demo","quick-demo","training-1","training-2","training-3"] as const;
export const ROM_CHECK_MIN_SPAN_DEG = 5 as const;
