"""``openapi.yaml`` at the repository root is generated from the app by this module.

Run ``python -m service.openapi`` after changing the API; a test fails when the
committed file and the app disagree.
"""

from __future__ import annotations

import sys
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parent.parent


def openapi_yaml(app=None) -> str:
    """The app's OpenAPI document as YAML text (keys in the app's order)."""
    if app is None:
        from .app import create_app

        app = create_app(":memory:", token="unused")
    return yaml.safe_dump(app.openapi(), sort_keys=False, allow_unicode=True, width=100)


def main() -> int:
    (ROOT / "openapi.yaml").write_text(openapi_yaml())
    print(f"wrote {ROOT / 'openapi.yaml'}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
