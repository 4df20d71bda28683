"""A command group listed from a table and built on demand (``mesh run``, ``mesh bench``).

The group's help lists each command by one line from the table and builds none of them; a command is
built (its module imported) only when it runs or shows its own help, so ``mesh run --help`` and
``mesh bench --help`` stay as light as ``mesh --help``.
"""

from __future__ import annotations

import typer

_click = typer.core._click  # the click that typer >= 0.29 ships and builds its commands with


class TableGroup(typer.core.TyperGroup):
    """Subclasses give :meth:`table` (name -> the line the group's help shows) and :meth:`build`."""

    _listing = False  # True while the group's own help is written: commands are shown, not built
    kind = "command"  # what a command of the group is, for the usage error naming the known ones

    def table(self) -> dict[str, str]:
        raise NotImplementedError

    def build(self, name: str) -> _click.Command:
        raise NotImplementedError

    def list_commands(self, ctx: _click.Context) -> list[str]:
        return list(self.table())

    def get_command(self, ctx: _click.Context, cmd_name: str) -> _click.Command | None:
        table = self.table()
        if cmd_name not in table:
            return None
        if self._listing:
            return typer.core.TyperCommand(name=cmd_name, help=table[cmd_name])
        return self.build(cmd_name)

    def resolve_command(self, ctx: _click.Context, args: list[str]) -> tuple[str | None, _click.Command | None,
                                                                            list[str]]:
        names = self.table()
        if args and args[0] not in names and not args[0].startswith("-"):
            raise _click.exceptions.UsageError(
                f"No {self.kind} {args[0]!r}; the {self.kind}s are {', '.join(names) or 'none'}.", ctx)
        return super().resolve_command(ctx, args)

    def format_help(self, ctx: _click.Context, formatter: _click.HelpFormatter) -> None:
        self._listing = True
        try:
            super().format_help(ctx, formatter)
        finally:
            self._listing = False


__all__ = ["TableGroup"]
