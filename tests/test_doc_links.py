"""Every claim's evidence can be found: the relative links of the user documents resolve (to a
heading where they name one), and each `results/NAME` that a document, tool or module cites is
either at the tip or has its row in the index of results/README.md (which says at which commit
a removed folder is whole)."""

import re
from pathlib import Path

from tests.test_repository_size import tracked_files

ROOT = Path(__file__).resolve().parents[1]
DOCUMENTS = [
    ROOT / "README.md",
    ROOT / "BENCHMARKS.md",
    ROOT / "results" / "README.md",
    *sorted((ROOT / "docs").rglob("*.md")),
]
#: Where code and configuration cite experiments in comments.
SOURCES = ["robot_model", "sim", "controllers", "bilateral", "learning", "tools", "Makefile"]
LINK = re.compile(r"\]\(([^)\s]+)\)")
FOLDER = re.compile(r"results/([A-Za-z0-9_]+)")
#: A path into the project's documents or code as a comment or a document cites it.
PACKAGES = "docs|tests|tools|bilateral|learning|controllers|sim|robot_model"
CITED_PATH = re.compile(rf"(?<![\w./])((?:{PACKAGES})/[\w/]+\.(?:md|py))")
#: Placeholders and scratch names that documents and tests use for no real folder.
NOT_FOLDERS = {"NAME", "README"}


def source_texts() -> list[tuple[Path, str]]:
    out = [(p, p.read_text()) for p in DOCUMENTS]
    for name in SOURCES:
        path = ROOT / name
        files = [path] if path.is_file() else sorted(path.rglob("*"))
        for f in files:
            if f.suffix in {".py", ".toml", ".md", ".sh", ""} and f.is_file():
                if "__pycache__" not in f.parts:
                    out.append((f, f.read_text(errors="replace")))
    return out


def folders_at_tip() -> set[str]:
    """The results/ folders that hold a tracked file."""
    return {p.split("/")[1] for p in tracked_files() if re.match(r"results/[^/]+/", p)}


def indexed_folders() -> set[str]:
    text = (ROOT / "results" / "README.md").read_text()
    return set(re.findall(r"^\| `([A-Za-z0-9_]+)` \|", text, flags=re.MULTILINE))


def heading_anchors(path: Path) -> set[str]:
    """The anchors GitHub gives a Markdown file's headings (outside code blocks)."""
    anchors, fenced = set(), False
    for line in path.read_text().splitlines():
        if line.startswith("```"):
            fenced = not fenced
        match = None if fenced else re.match(r"#{1,6} (.+)", line)
        if match:
            text = re.sub(r"[^\w\- ]", "", match.group(1).strip().lower())
            anchors.add(text.replace(" ", "-"))
    return anchors


def test_heading_anchors_follow_github(tmp_path):
    doc = tmp_path / "doc.md"
    doc.write_text(
        "# Benchmarks\n## The demo's history\n### Chunked (family `chunked`, `cpu` preset)\n"
        "```sh\n# a shell comment, not a heading\n```\n"
    )
    assert heading_anchors(doc) == {
        "benchmarks",
        "the-demos-history",
        "chunked-family-chunked-cpu-preset",
    }


def test_every_relative_link_of_the_documents_resolves():
    broken = []
    for doc in DOCUMENTS:
        for target in LINK.findall(doc.read_text()):
            if re.match(r"[a-z]+:", target):
                continue
            name, _, anchor = target.partition("#")
            path = doc.parent / name if name else doc
            if not path.exists():
                broken.append(f"{doc.relative_to(ROOT)}: {target}")
            elif anchor and path.suffix == ".md" and anchor not in heading_anchors(path):
                broken.append(f"{doc.relative_to(ROOT)}: {target} (no such heading)")
    assert broken == []


def test_every_cited_results_folder_is_at_the_tip_or_in_the_index():
    index, at_tip = indexed_folders(), folders_at_tip()
    assert {"table1", "chunked", "wipe"} <= index, "the index table is not where it was"
    unknown = []
    for path, text in source_texts():
        for name in set(FOLDER.findall(text)) - NOT_FOLDERS:
            if name not in at_tip and name not in index:
                unknown.append(f"{path.relative_to(ROOT)}: results/{name}")
    assert unknown == [], "cite a folder of results/README.md's index, or add its row there"


def test_every_folder_at_the_tip_has_its_row_in_the_index():
    assert folders_at_tip() - {"figures"} - indexed_folders() == set()


def test_every_path_a_document_or_a_comment_cites_exists():
    """Paths such as `docs/reference/crane_x7.md` in code comments and documents resolve, so
    a clone can check where its numbers come from."""
    missing = []
    for path, text in source_texts():
        for cited in set(CITED_PATH.findall(text)) - {"tools/NAME.py"}:  # a placeholder
            if not (ROOT / cited).exists():
                missing.append(f"{path.relative_to(ROOT)}: {cited}")
    assert missing == []


def test_nothing_cites_a_file_outside_the_repository():
    outside = "../" + "shared"  # spelt in two parts: this file does not cite it
    citing = [p for p in tracked_files() if outside in (ROOT / p).read_text(errors="replace")]
    assert citing == []
