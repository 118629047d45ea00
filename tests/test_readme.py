"""README.md's settings table is generated from ``server.settings.Settings``: this test regenerates it and
fails when the README's copy differs (``python tests/test_readme.py`` prints the table to paste)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from pydantic.fields import FieldInfo

from server.settings import Settings

ROOT = Path(__file__).resolve().parent.parent
BEGIN = "<!-- settings table: generated from server/settings.py, checked by tests/test_readme.py -->"
END = "<!-- end of the settings table -->"


def _default(value: Any) -> str:
    if value is None:
        return "unset"
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, Path):
        return f"`{value.relative_to(ROOT)}/`" if value.is_relative_to(ROOT) else f"`{value}`"
    if isinstance(value, tuple | list):  # pydantic-settings reads these variables as JSON
        return f"`{json.dumps(list(value))}`"
    if isinstance(value, float):
        return f"{value:g}"
    return str(value)


def _row(name: str, field: FieldInfo) -> str:
    env = f"HYBRID_PLANNER_{name.upper()}"
    description = (field.description or "").replace("|", "\\|")
    return f"| `{name}` | `{env}` | {_default(field.default)} | {description} |"


def settings_table() -> str:
    """The Markdown table of every setting: name, environment variable, default, description."""
    rows = [_row(name, field) for name, field in Settings.model_fields.items()]
    return "\n".join(
        ["| setting | environment variable | default | what it does |", "| --- | --- | --- | --- |", *rows]
    )


def readme_table() -> str:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    assert BEGIN in text and END in text, f"README.md lost the settings table's markers {BEGIN!r} ... {END!r}"
    return text.split(BEGIN, 1)[1].split(END, 1)[0].strip()


def test_the_readme_settings_table_matches_the_settings():
    expected = settings_table()
    assert readme_table() == expected, (
        "README.md's settings table differs from server/settings.py; replace it with the output of "
        "`.venv/bin/python tests/test_readme.py`:\n" + expected
    )


def test_every_setting_has_a_description():
    assert [n for n, f in Settings.model_fields.items() if not f.description] == []


if __name__ == "__main__":
    print(settings_table())
