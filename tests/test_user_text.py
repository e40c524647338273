"""User-facing text (help, messages, report, CSV cells, configuration docs) points to docs/, never to SPEC or issues.

Every string literal of the shipped packages that is not a docstring is text a user may see
(an error message, a help line, a caption, a CSV cell); the default configuration files are
read by users too. None of them may send the user to SPEC.md or to an issue tracker.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SHIPPED = ("juggle_analysis", "pipelines", "reports", "synthetic")
FORBIDDEN = re.compile(r"\bSPEC\b|(?i:\bissues?\s*#?\d+|issues show)")


def _docstring_nodes(tree: ast.AST) -> set[int]:
    ids = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            body = getattr(node, "body", [])
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
                ids.add(id(body[0].value))
    return ids


def user_strings(path: Path):
    """(line, text) of every string literal of a module that is not a docstring."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    docs = _docstring_nodes(tree)
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in docs:
            yield node.lineno, node.value


def test_the_scanner_sees_messages_and_skips_docstrings(tmp_path):
    p = tmp_path / "m.py"
    p.write_text('"""Module doc, SPEC §1."""\ndef f():\n    """SPEC §2."""\n    raise ValueError(f"bad (SPEC §{3})")\n')
    found = [t for _, t in user_strings(p) if FORBIDDEN.search(t)]
    assert found == ["bad (SPEC §"]


def test_no_user_facing_string_mentions_spec_or_issues():
    bad = []
    for pkg in SHIPPED:
        for path in sorted((REPO / pkg).rglob("*.py")):
            for line, text in user_strings(path):
                if FORBIDDEN.search(text):
                    bad.append(f"{path.relative_to(REPO)}:{line}: {text!r}")
        for path in sorted((REPO / pkg).rglob("*.toml")):
            for i, text in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
                if FORBIDDEN.search(text):
                    bad.append(f"{path.relative_to(REPO)}:{i}: {text!r}")
    assert not bad, "\n".join(bad)


def test_user_docs_exist_where_user_text_points():
    pointed = set()
    for pkg in SHIPPED:
        for path in sorted((REPO / pkg).rglob("*.py")):
            for _, text in user_strings(path):
                pointed |= set(re.findall(r"docs/[a-z0-9_-]+\.md", text))
    assert pointed, "user text points to no documentation page"
    missing = sorted(p for p in pointed if not (REPO / p).is_file())
    assert not missing, missing


def test_command_help_mentions_no_spec():
    from click.testing import CliRunner
    from juggle.pipelines.cli import main

    ctx = main.make_context("juggle", [], resilient_parsing=True)
    names = main.list_commands(ctx)
    assert {"run", "report", "synth", "validate", "demo"} <= set(names)
    for args in [["--help"]] + [[n, "--help"] for n in names]:
        r = CliRunner().invoke(main, args)
        assert r.exit_code == 0, (args, r.output)
        assert not FORBIDDEN.search(r.output), (args, r.output)
