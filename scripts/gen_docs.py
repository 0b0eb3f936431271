"""Regenerate the parameter table in msg_docs/parameters.md from the schema."""

from pathlib import Path

from fluid_ros.run import schema

DOC = Path(__file__).resolve().parents[1] / 'msg_docs' / 'parameters.md'
BEGIN, END = '<!-- BEGIN GENERATED TABLE -->', '<!-- END GENERATED TABLE -->'


def updated(text: str) -> str:
    """``text`` with the generated table replaced by the current one."""
    head, _, rest = text.partition(BEGIN)
    _, _, tail = rest.partition(END)
    return f'{head}{BEGIN}\n{schema.render_markdown()}{END}{tail}'


if __name__ == '__main__':
    DOC.write_text(updated(DOC.read_text(encoding='utf-8')), encoding='utf-8')
