"""Shared by the benchmark scripts: the machine description printed beside every table."""
from __future__ import annotations

import os
import platform


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    return f"{platform.system()} {cpu}, {os.cpu_count()} cores, Python {platform.python_version()}"


def write_results(out_dir, stem: str, result: dict, lines: list[str]) -> None:
    """Write `<stem>.json` (all numbers) and `<stem>.md` (the table) into out_dir, and print the table."""
    from pathlib import Path

    from src.core.atomic import write_json, write_text

    out = Path(out_dir)
    write_json(out / f"{stem}.json", result)
    write_text(out / f"{stem}.md", "\n".join(lines) + "\n")
    print("\n".join(lines))
    print(f"\nwrote {out / f'{stem}.json'} and {out / f'{stem}.md'}")
