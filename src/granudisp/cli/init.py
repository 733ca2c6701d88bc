"""``granudisp init``: a commented scenario template to start from."""

from __future__ import annotations

from pathlib import Path

import click

from .options import CommandError, output_option, write_text

#: KIND -> (template file in granudisp/templates, what it describes)
KINDS = {
    "landslide": ("landslide.toml", "a debris avalanche (geophysical, speed given)"),
    "chute": ("chute.toml", "a laboratory chute (speed from the mu(I) rheology)"),
    "dryer": ("dryer.toml", "a vibrated conveyor dryer (constant diffusivity)"),
    "table": ("table.toml", "a measured profile (velocity and diffusivity from a table)"),
}
#: The profile table the ``table`` template reads, written beside it.
TABLE_PROFILE = "table_profile.csv"


def template_text(name: str) -> str:
    """The text of the packaged template ``name`` (granudisp/templates)."""
    from importlib.resources import files

    return files("granudisp").joinpath("templates", name).read_text(encoding="utf-8")


@click.command()
@click.argument("kind", type=click.Choice(list(KINDS)))
@output_option
@click.option("--force", is_flag=True, help="Replace an existing file (without it, an existing -o FILE is kept).")
def init(kind, output, force):
    """Write a commented scenario template of KIND that `granudisp estimate` accepts as it is.

    \b
    KIND:
      landslide  a debris avalanche (geophysical, speed given)
      chute      a laboratory chute (speed from the mu(I) rheology)
      dryer      a vibrated conveyor dryer (constant diffusivity)
      table      a measured profile: also writes its profile table, NAME.profile.csv, beside
                 the scenario (profile.csv in the current folder when writing to standard output)

    \b
    Examples:
      granudisp init landslide -o my_slide.toml && granudisp estimate my_slide.toml
      granudisp init table -o dem.toml
      granudisp init chute | less
    """
    from ..safeio import check_target

    check_target(output)  # an empty path or 'name/' before anything (the profile table) is written
    template, _ = KINDS[kind]
    text = template_text(template)
    to_file = bool(output) and output != "-"
    targets = [Path(output)] if to_file else []
    profile = None
    if kind == "table":
        profile = Path(output).with_suffix(".profile.csv") if to_file else Path("profile.csv")
        text = text.replace(f'file = "{TABLE_PROFILE}"', f'file = "{profile.name}"')
        targets.append(profile)
    if not force:
        existing = [str(path) for path in targets if path.exists() and path.is_file()]
        if existing:
            raise CommandError(f"{', '.join(existing)}: already exists (expected a new file name, or --force to "
                               "replace it)")
    if profile is not None:
        write_text(str(profile), template_text(TABLE_PROFILE))
    write_text(output, text)
