"""`python -m btmg_cli`: the `btmg` command."""

from btmg_cli.commands.app import main

main()
