"""``qft-check-specs FILE...``: ``qft check`` on each design spec among the files (the pre-commit hook).

Files that are not qft design specs (no top-level ``qft:`` key, e.g. a flight spec) are skipped.
Exit code: 2 or 3 if any check could not run (the worst of them), else 1 if any spec fails,
else 0. Each check prints its report; a summary line per file goes to standard error.
"""

from __future__ import annotations

import sys

__all__ = ["main"]


def _is_design_spec(path: str) -> bool:
    from qft.errors import QFTError
    from qft.yamlsafe import load_yaml, read_text_capped

    try:
        data = load_yaml(read_text_capped(path), path)
    except (QFTError, OSError, ValueError):
        return True                 # let qft check report what is wrong with it
    return isinstance(data, dict) and "qft" in data


def main(argv=None) -> int:
    from .main import run

    files = list(sys.argv[1:] if argv is None else argv)
    codes = []
    for path in files:
        if not _is_design_spec(path):
            print(f"qft-check-specs: {path}: not a qft design spec, skipped", file=sys.stderr)
            continue
        code = run(["check", path])
        codes.append(code)
        print(f"qft-check-specs: {path}: exit {code}", file=sys.stderr)
    errors = [c for c in codes if c >= 2]
    if errors:
        return max(errors)
    return 1 if any(c == 1 for c in codes) else 0


if __name__ == "__main__":
    sys.exit(main())
