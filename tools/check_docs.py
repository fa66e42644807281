"""The docs check of `make lint`: links resolve, pictures exist, shown commands parse.

- every relative link in README.md and docs/*.md names a file that exists, and a `#anchor`
  into a markdown page names one of its headings;
- every `img/...` picture mentioned in those pages or in a run record (docs/results/*.json)
  exists under docs/img/;
- every `vrdemo ...` line in a fenced block of README.md and docs/results.md parses:
  `vrdemo ... --help` exits 0, so the command path exists and its options are known.

Nothing runs but the command line's own parser; no network. Prints one line per problem
(file:line: what) and exits 1 if there is any.

    python tools/check_docs.py [ROOT]
"""

from __future__ import annotations

import re
import shlex
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
LINK = re.compile(r"!?\[(?:[^\]\[]|\[[^\]]*\])*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
PICTURE = re.compile(r"(?<![\w/.-])(?:docs/)?img/[\w./-]+\.(?:png|jpe?g|gif|svg)")
FENCE = re.compile(r"^\s*(```|~~~)")
COMMAND_PAGES = ("README.md", "docs/results.md")


def pages(root: Path) -> list[Path]:
    return [root / "README.md", *sorted((root / "docs").glob("*.md"))]


def _prose_lines(text: str):
    """(line number, line) outside fenced blocks, with inline code taken out."""
    fenced = False
    for n, line in enumerate(text.splitlines(), start=1):
        if FENCE.match(line):
            fenced = not fenced
            continue
        if not fenced:
            yield n, re.sub(r"`[^`]*`", "", line)


def headings(path: Path) -> set[str]:
    from vrdemo.evaluation.results_page import slug

    found: dict[str, int] = {}
    anchors = set()
    for _, line in _prose_lines(path.read_text()):
        match = re.match(r"#{1,6}\s+(.*?)\s*#*\s*$", line)
        if match:
            base = slug(match.group(1))
            count = found.get(base, 0)
            anchors.add(base if count == 0 else f"{base}-{count}")
            found[base] = count + 1
    return anchors


def check_links(root: Path) -> list[str]:
    problems = []
    for page in pages(root):
        text = page.read_text()
        fenced = False
        for n, line in enumerate(text.splitlines(), start=1):
            if FENCE.match(line):
                fenced = not fenced
                continue
            if fenced:
                continue
            prose = re.sub(r"`[^`]*`", "", line)
            where = f"{page.relative_to(root)}:{n}"
            for target in LINK.findall(prose):
                if re.match(r"[a-z][a-z0-9+.-]*:", target) or PICTURE.fullmatch(target):
                    continue  # https:, mailto:; pictures are the picture check's
                file_part, _, anchor = target.partition("#")
                path = (page.parent / file_part).resolve() if file_part else page
                if not path.exists():
                    problems.append(f"{where}: link to {target}: {file_part} does not exist")
                elif anchor and path.suffix == ".md" and anchor not in headings(path):
                    problems.append(f"{where}: link to {target}: {path.name} has no heading #{anchor}")
            for picture in PICTURE.findall(line):
                base = root if picture.startswith("docs/") else root / "docs"
                if not (base / picture).is_file():
                    problems.append(f"{where}: picture {picture} does not exist")
    for record in sorted((root / "docs" / "results").glob("*.json")):
        for picture in PICTURE.findall(record.read_text()):
            base = root if picture.startswith("docs/") else root / "docs"
            if not (base / picture).is_file():
                problems.append(f"{record.relative_to(root)}: picture {picture} does not exist")
    return problems


def shown_commands(path: Path):
    """(line number, argument list) of every `vrdemo ...` line in the page's fenced blocks."""
    fenced = False
    pending, start = "", 0
    for n, line in enumerate(path.read_text().splitlines(), start=1):
        if FENCE.match(line):
            fenced = not fenced
            continue
        if not fenced:
            continue
        text = line.strip().removeprefix("$ ")
        if pending:
            text, pending = pending + " " + text, ""
        elif not text.startswith("vrdemo "):
            continue
        else:
            start = n
        if text.endswith("\\"):
            pending = text[:-1]
            continue
        try:
            words = shlex.split(text, comments=True)
        except ValueError as exc:
            yield start, None, f"cannot split {text!r}: {exc}"
            continue
        yield start, words[1:], None


def check_commands(root: Path, page_names=COMMAND_PAGES) -> list[str]:
    from typer.testing import CliRunner

    from vrdemo.cli import app

    runner = CliRunner()
    problems = []
    for name in page_names:
        path = root / name
        if not path.is_file():
            continue
        for n, args, error in shown_commands(path):
            where = f"{name}:{n}"
            if args is None:
                problems.append(f"{where}: {error}")
                continue
            result = runner.invoke(app, [*args, "--help"])
            if result.exit_code != 0:
                lines = [s.strip(" │╭╮╰╯─") for s in (result.output or str(result.exception)).splitlines()]
                reason = next((s for s in reversed(lines) if s), f"exit {result.exit_code}")
                problems.append(f"{where}: `vrdemo {' '.join(args)}` does not parse: {reason}")
    return problems


def main(argv: list[str]) -> int:
    root = Path(argv[0]).resolve() if argv else ROOT
    sys.path.insert(0, str(root))
    problems = check_links(root) + check_commands(root)
    for problem in problems:
        print(problem)
    if problems:
        print(f"docs check: {len(problems)} problem(s)", file=sys.stderr)
        return 1
    print("docs check: links, pictures and shown commands all resolve")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
