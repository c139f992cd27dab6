"""The front end's Fugl-Meyer and Ashworth catalogue is generated, never copied."""

from __future__ import annotations

from pathlib import Path

from backend.services.assessment_catalogue_ts import assessment_catalogue_typescript

ROOT = Path(__file__).resolve().parents[2]


def test_generated_frontend_module_is_current() -> None:
    """`make openapi` writes it; edit training/assessments.py and rerun, never the file."""
    path = ROOT / "frontend" / "src" / "assessmentCatalogue.gen.ts"
    assert path.read_text(encoding="utf-8") == assessment_catalogue_typescript()


def test_openapi_names_every_item_with_its_scores() -> None:
    from backend.app import create_app
    from backend.settings import Settings

    schema = create_app(Settings(database_url="sqlite://"), bootstrap_admin=False).openapi()
    items = schema["components"]["schemas"]["FmaItems"]
    assert items["additionalProperties"] is False
    reflex = items["properties"]["a_reflex_flexors"]
    assert {"enum": [0, 2], "type": "integer"} in reflex["anyOf"]
    assert "Hook grasp" in items["properties"]["c_grasp_a_hook"]["description"]
