"""A small report model rendered to both ``report.md`` and ``report.html``.

One structure, two renderings, so the Markdown and the HTML never disagree. The HTML is
self-contained apart from the images next to it.
"""

from __future__ import annotations

import html
import os
from dataclasses import dataclass, field
from pathlib import Path

from semantic_perception.common.atomic import atomic_write_text


@dataclass
class _Block:
    kind: str
    payload: object


@dataclass
class Report:
    title: str
    blocks: list[_Block] = field(default_factory=list)

    def heading(self, text: str, level: int = 2) -> None:
        self.blocks.append(_Block('heading', (level, text)))

    def paragraph(self, text: str) -> None:
        self.blocks.append(_Block('paragraph', text))

    def note(self, text: str) -> None:
        """A highlighted remark (e.g. 'the classifier is simulated')."""
        self.blocks.append(_Block('note', text))

    def bullets(self, items: list[str]) -> None:
        self.blocks.append(_Block('bullets', list(items)))

    def table(self, header: list[str], rows: list[list[str]]) -> None:
        self.blocks.append(_Block('table', (list(header), [list(r) for r in rows])))

    def image(self, path: str, caption: str) -> None:
        """``path`` relative to the report's directory."""
        self.blocks.append(_Block('image', (path, caption)))

    def code(self, text: str) -> None:
        self.blocks.append(_Block('code', text))

    # -- rendering ---------------------------------------------------------------------------
    def markdown(self) -> str:
        out = [f'# {self.title}', '']
        for b in self.blocks:
            if b.kind == 'heading':
                level, text = b.payload
                out += ['#' * level + ' ' + text, '']
            elif b.kind == 'paragraph':
                out += [b.payload, '']
            elif b.kind == 'note':
                out += [f'> **Note.** {b.payload}', '']
            elif b.kind == 'bullets':
                out += [f'- {item}' for item in b.payload] + ['']
            elif b.kind == 'table':
                header, rows = b.payload
                out.append('| ' + ' | '.join(header) + ' |')
                out.append('|' + '|'.join('---' for _ in header) + '|')
                out += ['| ' + ' | '.join(_md_cell(c) for c in row) + ' |' for row in rows]
                out.append('')
            elif b.kind == 'image':
                path, caption = b.payload
                out += [f'![{caption}]({path})', '', f'*{caption}*', '']
            elif b.kind == 'code':
                out += ['```', b.payload.rstrip('\n'), '```', '']
        return '\n'.join(out).rstrip('\n') + '\n'

    def html(self) -> str:
        e = html.escape
        out = ['<!DOCTYPE html>', '<html lang="en"><head><meta charset="utf-8">',
               f'<title>{e(self.title)}</title>',
               '<style>body{font-family:sans-serif;max-width:60em;margin:2em auto;'
               'padding:0 1em;color:#222}table{border-collapse:collapse;margin:1em 0}'
               'td,th{border:1px solid #bbb;padding:.25em .6em;text-align:left}'
               'th{background:#eee}img{max-width:100%}figure{margin:1em 0}'
               'figcaption{font-style:italic;color:#555}.note{background:#fff4d6;'
               'border-left:4px solid #e0a800;padding:.5em 1em}pre{background:#f4f4f4;'
               'padding:.5em}</style></head><body>', f'<h1>{e(self.title)}</h1>']
        for b in self.blocks:
            if b.kind == 'heading':
                level, text = b.payload
                out.append(f'<h{level}>{e(text)}</h{level}>')
            elif b.kind == 'paragraph':
                out.append(f'<p>{e(b.payload)}</p>')
            elif b.kind == 'note':
                out.append(f'<p class="note"><strong>Note.</strong> {e(b.payload)}</p>')
            elif b.kind == 'bullets':
                out.append('<ul>' + ''.join(f'<li>{e(i)}</li>' for i in b.payload) + '</ul>')
            elif b.kind == 'table':
                header, rows = b.payload
                out.append('<table><thead><tr>' + ''.join(f'<th>{e(h)}</th>' for h in header)
                           + '</tr></thead><tbody>')
                out += ['<tr>' + ''.join(f'<td>{e(str(c))}</td>' for c in row) + '</tr>'
                        for row in rows]
                out.append('</tbody></table>')
            elif b.kind == 'image':
                path, caption = b.payload
                out.append(f'<figure><img src="{e(path)}" alt="{e(caption)}">'
                           f'<figcaption>{e(caption)}</figcaption></figure>')
            elif b.kind == 'code':
                out.append(f'<pre>{e(b.payload)}</pre>')
        out.append('</body></html>')
        return '\n'.join(out) + '\n'

    def write(self, directory: str | os.PathLike, stem: str = 'report') -> tuple[Path, Path]:
        directory = Path(directory)
        md, page = directory / f'{stem}.md', directory / f'{stem}.html'
        atomic_write_text(md, self.markdown())
        atomic_write_text(page, self.html())
        return md, page


def _md_cell(value: object) -> str:
    return str(value).replace('|', '\\|').replace('\n', ' ')
