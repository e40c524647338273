"""The user documentation against the code: the configuration page is the schema's table.

docs/configuration.md holds, between two markers, a table generated from the configuration
schema and the default file. The test fails when they drift; regenerate the block with
``python tests/test_docs.py``.
"""

from __future__ import annotations

from pathlib import Path

from juggle.pipelines.config import SCHEMA, load_config

REPO = Path(__file__).resolve().parents[1]
PAGE = REPO / "docs" / "configuration.md"
BEGIN = "<!-- BEGIN generated from the configuration schema: python tests/test_docs.py -->"
END = "<!-- END generated -->"


def _fmt(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, list):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{}" if not v else "{…}"
    return f"{v:g}" if isinstance(v, float) else str(v)


def _range(spec) -> str:
    parts = []
    if spec.choices:
        parts.append(" / ".join(_fmt(c) for c in spec.choices))
    if spec.item_choices:
        parts.append("items: " + " / ".join(_fmt(c) for c in spec.item_choices))
    if spec.min is not None:
        parts.append(f"{'>' if spec.min_exclusive else '≥'} {spec.min:g}")
    if spec.max is not None:
        parts.append(f"≤ {spec.max:g}")
    return ", ".join(parts)


def config_tables() -> str:
    """One Markdown table per section: key, default, allowed values, meaning."""
    values = load_config().values
    out = []
    for sec, keys in SCHEMA.items():
        out += [f"### [{sec}]", "", "| key | default | allowed | meaning |", "|---|---|---|---|"]
        for k, spec in keys.items():
            doc = spec.doc.replace("|", "\\|")
            out.append(f"| `{k}` | `{_fmt(values[f'{sec}.{k}'])}` | {_range(spec)} | {doc} |")
        out.append("")
    return "\n".join(out).rstrip("\n")


def _block(text: str) -> str:
    return text[text.index(BEGIN) + len(BEGIN) : text.index(END)].strip("\n")


def test_configuration_page_lists_every_key_with_its_default():
    text = PAGE.read_text(encoding="utf-8")
    assert _block(text) == config_tables(), "docs/configuration.md is stale: run `python tests/test_docs.py`"
    for sec, keys in SCHEMA.items():
        for k in keys:
            assert f"| `{k}` |" in text, f"{sec}.{k}"


def test_user_pages_exist():
    for page in ("formats", "outputs", "configuration", "analysis", "model-notes"):
        assert (REPO / "docs" / f"{page}.md").stat().st_size > 500, page


if __name__ == "__main__":
    text = PAGE.read_text(encoding="utf-8")
    i, j = text.index(BEGIN) + len(BEGIN), text.index(END)
    PAGE.write_text(text[:i] + "\n" + config_tables() + "\n" + text[j:], encoding="utf-8")
    print(f"wrote {PAGE}")
