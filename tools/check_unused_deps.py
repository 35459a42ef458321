#!/usr/bin/env python3
"""Fails when a workspace crate declares a dependency its code never names.

For every member of the workspace (the root Cargo.toml's `members`), each
name under [dependencies], [dev-dependencies] and [build-dependencies] must
appear as a path (`name::`), in a `use`/`extern crate`, or as a macro
(`name!`) in some .rs file of that crate (src/, tests/, benches/, examples/,
build.rs). Dev-dependencies may also be used only by tests and benches; the
check is per crate, not per target, which is what keeps it simple and fast.
Plain Python 3.11 (tomllib), no dependencies:  python3 tools/check_unused_deps.py
"""

import pathlib
import re
import sys
import tomllib

ROOT = pathlib.Path(__file__).resolve().parent.parent
SECTIONS = ("dependencies", "dev-dependencies", "build-dependencies")


def sources(crate: pathlib.Path) -> str:
    files = [p for p in crate.rglob("*.rs") if "target" not in p.parts and "fuzz" not in p.relative_to(crate).parts]
    return "\n".join(p.read_text(encoding="utf-8", errors="replace") for p in files)


def used(name: str, text: str) -> bool:
    ident = re.escape(name.replace("-", "_"))
    return re.search(rf"(\b{ident}::|\buse\s+{ident}\b|\bextern\s+crate\s+{ident}\b|\b{ident}!)", text) is not None


def main() -> int:
    workspace = tomllib.loads((ROOT / "Cargo.toml").read_text())
    unused = []
    for member in workspace["workspace"]["members"]:
        crate = ROOT / member
        manifest = tomllib.loads((crate / "Cargo.toml").read_text())
        text = sources(crate)
        for section in SECTIONS:
            for name, spec in manifest.get(section, {}).items():
                crate_name = spec.get("package", name) if isinstance(spec, dict) else name
                if not used(name, text) and not used(crate_name, text):
                    unused.append(f"{member}: [{section}] {name}")
    for line in unused:
        print(f"unused dependency: {line}")
    print(f"checked {len(workspace['workspace']['members'])} crates: {len(unused)} unused dependencies")
    return 1 if unused else 0


if __name__ == "__main__":
    sys.exit(main())
