"""A report's checks of the paper's claims: one row each, and the README section that lists them.

A check states the paper's claim with its figure, the tolerance and why it is that wide, what the
run measured and whether the claim holds: True, False, or None when the stored results cannot
tell (a case missing, a value not recorded).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

SECTION = "## Against the paper's claims"


@dataclass
class Check:
    claim: str
    tolerance: str
    measured: str
    holds: bool | None


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def _verdict(holds: bool | None) -> str:
    return "not checked" if holds is None else ("yes" if holds else "**no**")


def section(checks: list[Check], regenerate: str, notes: list[str] = ()) -> list[str]:
    """The README's claims section: a summary line, how to regenerate it, the table and `notes`."""
    done = [c for c in checks if c.holds is not None]
    failed = [c for c in done if not c.holds]
    lines = [SECTION, "",
             f"**{len(done) - len(failed)} of {len(done)} checks hold**"
             + (f", {len(checks) - len(done)} not checked (the stored results cannot tell)"
                if len(done) < len(checks) else "") + ". "
             "Each row gives the paper's figure, the tolerance and its reason, and what this run measured. "
             f"This section is regenerated from `cases.json`, without running anything, by `{regenerate}`.", "",
             "| claim (the paper's figure) | tolerance, and why | measured | holds |", "| --- | --- | --- | --- |"]
    lines += [f"| {_cell(c.claim)} | {_cell(c.tolerance)} | {_cell(c.measured)} | {_verdict(c.holds)} |"
              for c in checks]
    return lines + [""] + ([*notes, ""] if notes else [])


def replace_section(text: str, new: list[str]) -> str:
    """`text` with its claims section (from SECTION to the next level-2 heading) replaced by `new`;
    appended when the text has none."""
    lines = text.splitlines()
    try:
        start = lines.index(SECTION)
    except ValueError:
        return text.rstrip("\n") + "\n\n" + "\n".join(new) + "\n"
    end = next((i for i in range(start + 1, len(lines)) if lines[i].startswith("## ")), len(lines))
    return "\n".join(lines[:start] + new + lines[end:]) + "\n"


def regenerate_command(module: str, out: Path) -> str:
    """The command that rewrites the claims section of the report in `out` from its cases.json: with
    `out` relative to the working directory when it lies below it (no machine paths in the report)."""
    out = Path(out)
    try:
        out = out.resolve().relative_to(Path.cwd().resolve())
    except ValueError:
        out = Path("REPORT_DIR")
    return f"python -m {module} --from-cases {(out / 'cases.json').as_posix()}"


def rewrite_readme(readme: Path, new: list[str]) -> Path:
    readme.write_text(replace_section(readme.read_text() if readme.exists() else "", new))
    return readme
