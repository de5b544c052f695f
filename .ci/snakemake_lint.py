"""`snakemake --lint` of the workflow, failing on every lint but one.

Allowed: "Specify a conda environment or container for each rule". The
workflow's software is the Debian package list and the pinned virtual
environment of workflow/envs/ (installed by `make setup`), and its native
stages are binaries built from plugins/, so a per-rule conda environment or
container would describe software the workflow does not run with.
"""

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ALLOWED = {"Specify a conda environment or container for each rule."}
SECTION = re.compile(r"^Lints for (.*):$")
TITLE = re.compile(r"^    \* (.*):$")


def main() -> int:
    command = [sys.executable, "-m", "snakemake", "-s", str(ROOT / "Snakefile"), "-d", str(ROOT), "--lint"]
    result = subprocess.run(command, capture_output=True, text=True)
    text = result.stdout + result.stderr
    if result.returncode == 0:
        return 0
    found, section = [], None
    for line in text.splitlines():
        if match := SECTION.match(line):
            section = match.group(1)
        elif (match := TITLE.match(line)) and section:
            found.append((section, match.group(1)))
    if not found:  # not lints: the workflow failed to parse
        print(text, file=sys.stderr)
        return 1
    problems = [(section, title) for section, title in found if title not in ALLOWED]
    for section, title in problems:
        print(f"{section}: {title}", file=sys.stderr)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
