"""``granudisp table``: reference tables from the closed forms."""

from __future__ import annotations

import click

from .. import defaults
from .options import AlphaSpec, console_for, output_option, write_text


@click.group()
def table():
    """Reference tables from the closed forms.

    \b
    Examples:
      granudisp table enhancement
      granudisp table enhancement --alpha 1,1.5,2 --format csv
      granudisp table enhancement --format json -o enhancement.json
    """


@table.command("enhancement")
@click.option("--alpha", "alpha", type=AlphaSpec(), default=defaults.ALPHA_SPEC, show_default=True,
              help="Exponents: start:stop:step (stop included), a list 1,1.5,2, or one value.")
@click.option("--format", "fmt", type=click.Choice(["table", "csv", "json"]), default="table", show_default=True,
              help="table: readable; csv: alpha,enhancement_savage_dai,enhancement_constant,case; json: a list of "
                   "objects with those keys (\"inf\" where f diverges).")
@output_option
def table_enhancement(alpha, fmt, output):
    """The enhancement factor f(α) for D ∝ γ̇ and constant D (paper Eq. 17), 𝒟 = D̄ (1 + f Pe²).

    The case column marks Couette (α = 1), Bagnold (3/2) and Poiseuille (2). For D ∝ γ̇,
    f is infinite (inf) for α ≥ 4.

    \b
    Examples:
      granudisp table enhancement --alpha 0.5:3.5:0.5
      granudisp table enhancement --alpha 1.5 --format json
    """
    from ..tables import csv_text, enhancement_rows, print_table

    rows = enhancement_rows(alpha)
    if fmt == "json":
        import json

        from ..display import json_value
        from ..tables import CSV_COLUMNS

        records = [dict(zip(CSV_COLUMNS, (json_value(r.alpha), json_value(r.savage_dai), json_value(r.constant),
                                          r.case))) for r in rows]
        write_text(output, json.dumps(records, indent=2, allow_nan=False) + "\n")
        return
    if fmt == "csv":
        write_text(output, csv_text(rows))
        return
    with console_for(output) as console:
        print_table(rows, console)
