"""axe-core in a real Chromium page: run it, keep the serious and critical findings, say them.

axe-core is a pinned devDependency of the front end (frontend/package.json), so
``make setup`` (npm ci) puts ``frontend/node_modules/axe-core/axe.min.js`` on disk;
it is injected into the page under test with Playwright's ``add_script_tag`` and
run against the whole document with the WCAG 2.0 A/AA and 2.1 AA rule tags.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
AXE_JS = ROOT / "frontend" / "node_modules" / "axe-core" / "axe.min.js"
TAGS = ("wcag2a", "wcag2aa", "wcag21a", "wcag21aa")
BLOCKING_IMPACTS = ("serious", "critical")

_RUN = """async (tags) => {
  const result = await window.axe.run(document, {
    runOnly: { type: 'tag', values: tags },
    resultTypes: ['violations'],
  });
  return result.violations.map((v) => ({
    id: v.id,
    impact: v.impact,
    help: v.help,
    helpUrl: v.helpUrl,
    nodes: v.nodes.map((n) => ({
      target: n.target.map(String).join(' '),
      html: n.html,
      impact: n.impact,
      summary: n.failureSummary || '',
    })),
  }));
}"""


def run_axe(page: Any) -> list[dict[str, Any]]:
    """All axe violations on the page as it is now (every impact)."""
    if not page.evaluate("() => typeof window.axe !== 'undefined'"):
        page.add_script_tag(path=str(AXE_JS))
    return list(page.evaluate(_RUN, list(TAGS)))


def blocking(violations: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The violations whose impact is serious or critical (what the issue forbids)."""
    return [v for v in violations if v.get("impact") in BLOCKING_IMPACTS]


def describe(violations: list[dict[str, Any]], where: str = "") -> str:
    """One readable block per rule: id, impact, what it asks, and each offending node."""
    if not violations:
        return f"{where}: no violations"
    lines = [f"{where}: {len(violations)} axe violation(s)"]
    for v in violations:
        lines.append(f"- [{v['impact']}] {v['id']}: {v['help']} ({v['helpUrl']})")
        for node in v["nodes"][:10]:
            lines.append(f"    at {node['target']}")
            lines.append(f"       {node['html'][:200]}")
            for part in node["summary"].splitlines():
                if part.strip():
                    lines.append(f"       {part.strip()}")
        if len(v["nodes"]) > 10:
            lines.append(f"    … and {len(v['nodes']) - 10} more node(s)")
    return "\n".join(lines)


def assert_no_serious_violations(page: Any, where: str) -> list[dict[str, Any]]:
    """Fail with a readable list if axe finds a serious or critical violation; returns all
    violations (the minor and moderate ones too, for a report)."""
    violations = run_axe(page)
    bad = blocking(violations)
    assert not bad, describe(bad, where)
    return violations
