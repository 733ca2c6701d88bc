"""``granudisp schema``: the JSON Schema of the scenario format, for editors that validate TOML."""

from __future__ import annotations

import click

from .options import output_option, write_text


@click.command()
@output_option
def schema(output):
    """Print the JSON Schema of the scenario format (every field with its dimension, SI unit,
    default, description and allowed values; a numeric field also takes a range table).

    Editors with TOML schema support (Taplo, Even Better TOML for VS Code) validate a scenario
    as it is typed when its first line names the schema: ``#:schema ./granudisp.schema.json``.

    \b
    Examples:
      granudisp schema -o granudisp.schema.json
      granudisp schema | python -m json.tool | less
    """
    import json

    from ..scenario import json_schema

    write_text(output, json.dumps(json_schema(), indent=2, ensure_ascii=False) + "\n")
