"""The documentation index: README's table lists every doc, user docs speak to users.

- README's "Documentation" table links every Markdown file under docs/ (the lab notes
  of docs/notes/ included), and every file it links exists;
- every figure under docs/figures/ is shown by some doc;
- no doc and not the README carries an internal issue number ("issue 9", "#12");
- the user docs carry no dated measurements: a date belongs to a lab note
  (docs/notes/), which a user doc links instead.
"""

import pathlib
import re

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
DOCS = ROOT / 'docs'
README = ROOT / 'README.md'
NOTES = DOCS / 'notes'

_ISSUE = re.compile(r'\bissues?\s*#?\s*\d+|(?<![\w/&#])#\d+\b', re.IGNORECASE)
_DATE = re.compile(r'\b20\d\d-[01]\d-[0-3]\d\b')


def _docs_table() -> str:
    text = README.read_text(encoding='utf-8')
    m = re.search(r'^## Documentation\n(.*?)(?=^## )', text, flags=re.M | re.S)
    assert m, 'README.md has no "Documentation" section'
    rows = [line for line in m.group(1).splitlines() if line.startswith('| [')]
    assert rows, 'README.md "Documentation" has no table of links'
    return '\n'.join(rows)


def _markdown_files():
    return sorted(p.relative_to(ROOT).as_posix() for p in DOCS.rglob('*.md'))


def _user_docs():
    return [README] + sorted(p for p in DOCS.rglob('*.md') if NOTES not in p.parents)


def test_the_readme_table_lists_every_doc():
    linked = re.findall(r'\]\(([^)#]+)\)', _docs_table())
    missing = [f for f in _markdown_files() if f not in linked]
    assert not missing, f'README.md "Documentation" does not list {missing}'
    absent = [f for f in linked if not (ROOT / f).is_file()]
    assert not absent, f'README.md "Documentation" links files that do not exist: {absent}'
    assert len(linked) == len(set(linked)), 'README.md "Documentation" lists a file twice'


def test_every_figure_is_shown_by_a_doc():
    texts = '\n'.join(p.read_text(encoding='utf-8') for p in DOCS.rglob('*.md'))
    figures = sorted((DOCS / 'figures').rglob('*.png'))
    unshown = [p.relative_to(ROOT).as_posix() for p in figures
               if p.relative_to(DOCS).as_posix() not in texts]
    assert not unshown, f'figures no doc shows: {unshown}'


@pytest.mark.parametrize('path', [README] + sorted(DOCS.rglob('*.md')),
                         ids=lambda p: p.relative_to(ROOT).as_posix())
def test_no_internal_issue_numbers(path):
    hits = [(i, m.group(0)) for i, line in enumerate(
        path.read_text(encoding='utf-8').splitlines(), 1) for m in _ISSUE.finditer(line)]
    assert not hits, f'{path.relative_to(ROOT)}: internal issue numbers {hits}'


@pytest.mark.parametrize('path', _user_docs(), ids=lambda p: p.relative_to(ROOT).as_posix())
def test_user_docs_leave_dated_measurements_to_the_lab_notes(path):
    hits = [(i, m.group(0)) for i, line in enumerate(
        path.read_text(encoding='utf-8').splitlines(), 1) for m in _DATE.finditer(line)
            if 'notes/' not in line]
    assert not hits, (f'{path.relative_to(ROOT)}: dated measurements {hits}; move the '
                      'measurement into a lab note under docs/notes/ and link it')


def test_the_issue_pattern_finds_what_it_is_for():
    for text in ('see issue 9', '(issue 7)', 'Issues #12', 'fixed in #31'):
        assert _ISSUE.search(text), text
    for text in ('docs/nodes.md#input-gates', 'x1 = 9', '&#39;', 'step 500'):
        assert not _ISSUE.search(text), text
